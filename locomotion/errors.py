"""Typed errors, and notes. Anything a user can get wrong raises `UserInputError`; the CLI prints it on
one line. A `note` tells the user, once per process, what the project changed on their behalf."""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable

_NOTED: set[str] = set()


class UserInputError(ValueError):
    """Bad input from the user (a name, file, key or value). The CLI exits with code 2."""


class DeviceError(RuntimeError):
    """A requested compute device (or renderer) is missing."""


class LearnerDiverged(RuntimeError):
    """A loss became NaN or infinite; the run stops before saving a broken model."""


def first_line(error: BaseException) -> str:
    """The first line of `error`'s message (for a one-line error), or its type's name when it has none."""
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def unknown_name(kind: str, name: str, valid: Iterable[str], plural: str | None = None) -> UserInputError:
    """`Unknown joint 'FR_hip'. Did you mean 'FR_hip_joint'? Valid joints are: [...]`; `plural` for
    the words that do not just add an s (`bodies`)."""
    valid = sorted(valid)
    return UserInputError(
        f"Unknown {kind} {name!r}.{did_you_mean(name, valid)} Valid {plural or kind + 's'} are: {valid}"
    )


def did_you_mean(name: str, valid: Iterable[str]) -> str:
    """` Did you mean 'x'?` for the closest of `valid`, or nothing."""
    close = difflib.get_close_matches(name, list(valid), n=1)
    return f" Did you mean {close[0]!r}?" if close else ""


def note(text: str) -> None:
    """Print `note: <text>` on stderr, the first time this process is told it."""
    if text not in _NOTED:
        _NOTED.add(text)
        print(f"note: {text}", file=sys.stderr)
