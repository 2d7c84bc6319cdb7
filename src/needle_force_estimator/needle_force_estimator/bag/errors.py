"""The bag layer's error, and its one-line rendering of other exceptions."""

from __future__ import annotations


class BagError(Exception):
    """Any failure of the bag layer: missing, unreadable, corrupt, unsupported bags, bad input."""


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split()) or type(exc).__name__
