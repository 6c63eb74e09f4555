"""Errors caused by bad user input. The CLI prints their message on one line and exits with code 2."""


class UserError(ValueError):
    """Base class of the errors the CLI reports as bad input."""
