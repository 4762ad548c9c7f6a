"""Errors a user can act on.

Every error raised for bad input is an :class:`InputError`: its message is one line that
names the field (or file) and says what is allowed. The command line prints it and exits
with status 2, without a traceback.
"""

from __future__ import annotations


class RobotprintError(Exception):
    """Base class of every error robotprint raises on purpose."""


class InputError(RobotprintError, ValueError):
    """Bad input: a scenario field, a design file, a target file or a command-line value.

    Parameters
    ----------
    message : str
        One line: the field or file, what was given, what is allowed.
    """

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))
