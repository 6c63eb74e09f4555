"""Errors the CLI reports on one line: bad user input (exit code 2), a diverged run (exit code 3) and a run
stopped by SIGTERM (exit code 143, the shell's code for it)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn


class UserError(ValueError):
    """Base class of the errors the CLI reports as bad input."""


class NonFiniteError(RuntimeError):
    """Training met a non-finite loss, reward, action or parameter and stopped before checkpointing it: the CLI
    exits with code 3 and the run's last checkpoint is the last good state."""


class TrainingStopped(RuntimeError):
    """Training received SIGTERM and stopped at the next episode boundary after writing a checkpoint there: the
    run continues exactly with ``ssoc train --resume RUN_DIR``."""

    def __init__(self, step: int, run_dir: str | Path | None = None) -> None:
        super().__init__(f"stopped by SIGTERM at step {step}, checkpoint written")
        self.step = step
        self.run_dir = run_dir

    def __reduce__(self) -> tuple:  # a pickled copy (a sweep worker's) rebuilds from the constructor's arguments
        return type(self), (self.step, self.run_dir)


class BudgetBelowStep(UserError):
    """A resume asked for fewer steps than its checkpoint has reached (``step``)."""

    def __init__(self, message: str, step: int) -> None:
        super().__init__(message)
        self.step = step

    def __reduce__(self) -> tuple:  # as TrainingStopped's: the default would call __init__(message) alone
        return type(self), (str(self), self.step)


class NothingToTrain(Exception):
    """A resume of a run that has finished (its checkpoint at the step budget, or every SSOC option done, and its
    summary.json written at that step): nothing is trained or written, and the CLI says so and exits with 0."""


def run_script(main: Callable[[], int | None]) -> NoReturn:
    """Run a benchmark script's ``main`` as the ``ssoc`` CLI runs a command: a :class:`UserError` is one line on
    stderr and exit code 2; Ctrl-C is one line and exit code 130 (the shell's code for SIGINT), not a traceback;
    otherwise exit with what ``main`` returns (``None`` is 0)."""
    name = Path(sys.argv[0]).name
    try:
        code = main()
    except UserError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)
    sys.exit(code or 0)
