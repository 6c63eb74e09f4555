"""Errors the CLI reports on one line: bad user input (exit code 2) and a diverged run (exit code 3)."""


class UserError(ValueError):
    """Base class of the errors the CLI reports as bad input."""


class NonFiniteError(RuntimeError):
    """Training met a non-finite loss, reward, action or parameter and stopped before checkpointing it: the CLI
    exits with code 3 and the run's last checkpoint is the last good state."""
