"""Errors a user can act on.

Every error raised for bad input is an :class:`InputError`: its message is one line that
names the field (or file) and says what is allowed. The command line prints it and exits
with status 2, without a traceback.
"""

from __future__ import annotations

import numbers
from typing import Any


class RobotprintError(Exception):
    """Base class of every error robotprint raises on purpose.

    Parameters
    ----------
    message : str
        What went wrong, kept as one line (runs of white space become one space).
    """

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class InputError(RobotprintError, ValueError):
    """Bad input: a scenario field, a design file, a target file or a command-line value.

    Parameters
    ----------
    message : str
        One line: the field or file, what was given, what is allowed.
    """


class DrawingError(RobotprintError):
    """Matplotlib could not draw a figure of valid results, e.g. coordinates near the
    largest float, whose ticks it cannot place. The results written before it are kept;
    the command line prints the one-line message and exits with status 1.

    Parameters
    ----------
    message : str
        One line: the figure's file and Matplotlib's reason.
    """


def check_whole_number(name: str, value: Any, minimum: int, optional: bool = False) -> None:
    """Refuse a Python argument ``name`` that is not a whole number >= ``minimum`` (None
    also allowed if ``optional``), with an :class:`InputError` naming it."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        allowed = f"a whole number >= {minimum}" + (" or None" if optional else "")
        raise InputError(f"{name}: must be {allowed}, got {value!r}")
