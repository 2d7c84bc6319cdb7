"""What the nodes account for, read from their summary lines (for load-robust assertions).

Every estimator node ends its run with a summary line naming, per input, the samples received
and those lost before delivery (``input_monitor.InputMonitor.summary``); robot_sim names what it
published. A test compares these instead of expecting every best-effort sample to arrive.
"""

from __future__ import annotations

import re
from typing import NamedTuple


class Received(NamedTuple):
    """One input's account: samples received and samples lost before delivery."""

    received: int
    lost: int


def inputs(log: str) -> dict[str, Received]:
    """The per-input accounts of a node's summary line(s) in ``log`` (the last of each)."""
    out: dict[str, Received] = {}
    for match in re.finditer(r'(\d+) (\w+) received, (?:(\d+) lost before delivery|none lost)',
                             log):
        out[match.group(2)] = Received(int(match.group(1)), int(match.group(3) or 0))
    return out


def sim_published(log: str) -> tuple[float, int]:
    """Simulated seconds and joint samples robot_sim published (its end-of-profile line)."""
    match = re.search(r'end of profile after ([\d.]+) s simulated .* (\d+) joint samples '
                      r'published', log)
    assert match, log[-3000:]
    return float(match.group(1)), int(match.group(2))


def check_closes(account: Received, published: int, what: str, *,
                 unaccounted: int = 20) -> None:
    """Received + counted loss equals what was published, but for a few unaccountable samples.

    Gaps are counted once the input's period is known (its first few samples) and only between
    samples that arrived, so up to ``unaccounted`` samples at either end may be missing from
    the account; everything else the publisher sent is either received or counted as lost.
    """
    total = account.received + account.lost
    assert account.received <= published, (what, account, published)
    assert published - unaccounted <= total <= published + 1, (what, account, published)
