"""Exceptions that mean "the user asked for something we cannot do".

The command line turns any :class:`UserError` into one line on stderr and exit status 2,
without a traceback; everything else is a bug and keeps its traceback.
"""

from __future__ import annotations
import difflib

__all__ = ["UserError", "MorphologyError", "SpecError", "did_you_mean"]


def did_you_mean(value: object, choices) -> str:
    """``" (did you mean 'x'?)"`` for the choice closest to ``value``, or ``""`` when none is close."""

    if not isinstance(value, str):
        return ""
    close = difflib.get_close_matches(value, [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class UserError(ValueError):
    """Bad input from a user: a file, a key, a value. The message is shown as is."""


class MorphologyError(UserError):
    """A morphology (leg directions and limits) that fails validation or cannot be read."""


class SpecError(UserError):
    """A study spec, search space or generator spec that is malformed.

    Messages follow ``<file>: <key>: <what was expected>, got <value>``.
    """
