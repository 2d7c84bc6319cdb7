"""The bag layer's error, its one-line rendering of other exceptions, the closing context."""

from __future__ import annotations

from types import TracebackType


class BagError(Exception):
    """Any failure of the bag layer: missing, unreadable, corrupt, unsupported bags, bad input."""


def one_line(exc: BaseException) -> str:
    """An exception's text on one line (its type name if it has none)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


class ClosesOnExit:
    """A context manager's exit for the readers and writers: ``close()``, also on an error."""

    def close(self) -> None:  # pragma: no cover - every subclass defines it
        """Release the resource."""
        raise NotImplementedError

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close, also when the block raised."""
        self.close()
