"""Errors of the calibration package."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence


def format_lines(lines: Sequence[int], limit: int = 8) -> str:
    """'lines 4, 9, 12 (and 3 more)' for a list of 1-based file line numbers."""
    shown = ", ".join(str(int(n)) for n in lines[:limit])
    more = f" (and {len(lines) - limit} more)" if len(lines) > limit else ""
    word = "line" if len(lines) == 1 else "lines"
    return f"{word} {shown}{more}"


class CalibrationDataError(ValueError):
    """A measured series cannot be used for calibration.

    The message names the file, the column (or mapping field) and the file line numbers
    (1-based, the header is line 1) so that the user can find and fix the problem.

    Attributes
    ----------
    path : the CSV or mapping file
    column : the column or mapping field concerned ('' if the whole file)
    lines : 1-based file line numbers concerned (may be empty)
    reason : the human-readable reason
    what : "column" (a CSV column) or "field" (a mapping field or CLI option)
    """

    def __init__(self, path: str | Path | None, column: str, reason: str, lines: Iterable[int] = (),
                 what: str = "column") -> None:
        self.path = str(path) if path is not None else "<memory>"
        self.column = column
        self.lines = tuple(int(n) for n in lines)
        self.reason = reason
        self.what = what
        where = f"{what} '{column}': " if column else ""
        at = f" ({format_lines(self.lines)})" if self.lines else ""
        super().__init__(f"{self.path}: {where}{reason}{at}")
