"""Progress of a long stage: a tqdm bar on a terminal, one line when it is done otherwise.

A log file or a CI job then holds one line per stage instead of a bar's carriage returns.
"""

from __future__ import annotations

import sys
from types import TracebackType
from typing import Any

__all__ = ['StageLine', 'progress_bar']


class StageLine:
    """The non-terminal form of a bar: counts, and says ``label: done (N unit)`` at the end."""

    def __init__(self, total: int, label: str, unit: str, *, quiet: bool) -> None:
        """Count towards ``total``; print nothing when ``quiet``."""
        self.total, self.label, self.unit, self.quiet = total, label, unit, quiet
        self.n = 0
        self._said = False

    def update(self, n: int = 1) -> None:
        """Count ``n`` more; say the line once the total is reached."""
        self.n += n
        if self.n >= self.total:
            self.close()

    def close(self) -> None:
        """Say the line (once), unless quiet."""
        if not self._said and not self.quiet:
            print(f'{self.label}: done ({self.n} {self.unit})', file=sys.stderr, flush=True)
        self._said = True

    def __enter__(self) -> StageLine:
        """The line itself."""
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Say the line when the stage ended without an error."""
        if kind is None:
            self.close()


def progress_bar(total: int, label: str, *, quiet: bool = False, unit: str = 'it',
                 leave: bool = True) -> Any:
    """A tqdm bar on stderr when it is a terminal, else a :class:`StageLine`."""
    if not sys.stderr.isatty():
        return StageLine(total, label, unit, quiet=quiet)
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit=unit, disable=quiet, file=sys.stderr, leave=leave)
