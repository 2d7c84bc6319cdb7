"""Accounting of an input stream by its stamps: samples lost before delivery, repeats, pauses.

A best-effort subscription loses samples silently when its reader falls behind; the node only
sees the stamps that arrive. :class:`InputMonitor` turns those stamps into counts a node reports
in its summary line and on ``/diagnostics`` (no rclpy here: the nodes and the tests share it).

Rules, for the stamp ``t`` of each sample against the previous accepted stamp ``t0`` and the
stream's nominal period ``T`` (learned: the median of the recent positive intervals, so no rate
has to be configured and a bag from another tool at another rate is accounted for correctly):

* ``t - t0 > 1.5 T`` and ``<= pause_limit``: ``round((t - t0) / T) - 1`` samples were lost;
* ``t - t0 > pause_limit``: the stream paused and resumed (a replay restarted, a robot idled):
  counted as a pause, not as loss (the estimators reset on such a gap anyway);
* ``t == t0``: a repeated stamp (counted; the node drops it or treats it as its own rule says);
* ``t < t0``: the stamp went back (counted; the estimators restart from it).

Until ``min_intervals`` intervals have been seen the period is unknown and gaps are not counted
(the first few milliseconds of a stream).
"""

from __future__ import annotations

import enum
import statistics
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from .params import ConfigError, ParameterConfig, param


class StampVerdict(enum.Enum):
    """What one stamp says about the stream."""

    FIRST = 'first'
    OK = 'ok'
    GAP = 'gap'
    PAUSE = 'pause'
    REPEATED = 'repeated'
    BACKWARDS = 'backwards'


class InputCounts(NamedTuple):
    """Counters of one input since the start (or a difference of two snapshots)."""

    received: int
    lost: int
    repeated: int
    backwards: int
    pauses: int

    def loss_fraction(self) -> float:
        """Lost / (received + lost), 0 when nothing was expected."""
        expected = self.received + self.lost
        return self.lost / expected if expected else 0.0

    def minus(self, other: InputCounts) -> InputCounts:
        """The counts since ``other`` was taken."""
        return InputCounts(*(a - b for a, b in zip(self, other, strict=True)))


class InputMonitor:
    """Counts the samples of one input stream that arrived, were lost, repeated or went back.

    Args:
        name: The input's name in reports (e.g. ``'joint_states'``).
        pause_limit: A gap longer than this [s] of stamp time is a pause, not loss.
        window: Number of recent intervals whose median is the nominal period.
        min_intervals: Intervals needed before gaps are counted.

    """

    def __init__(self, name: str, *, pause_limit: float = 1.0, window: int = 64,
                 min_intervals: int = 8) -> None:
        """Start with nothing seen."""
        self.name = name
        self.pause_limit = pause_limit
        self._intervals: deque[float] = deque(maxlen=window)
        self._min_intervals = min_intervals
        self._refresh = max(1, window // 2)  # intervals between two median updates
        self._period: float | None = None
        self._since_update = 0
        self.last_stamp: float | None = None
        self.last_arrival: float | None = None
        self.received = 0
        self.lost = 0
        self.repeated = 0
        self.backwards = 0
        self.pauses = 0

    @property
    def period(self) -> float | None:
        """The learned nominal period [s], None until enough intervals were seen."""
        return self._period

    def counts(self) -> InputCounts:
        """The counters so far."""
        return InputCounts(self.received, self.lost, self.repeated, self.backwards, self.pauses)

    def observe(self, stamp: float, arrival: float | None = None) -> StampVerdict:
        """Account for one sample.

        Args:
            stamp: The sample's header stamp [s].
            arrival: When it arrived [s, any monotonic clock], for :meth:`age`.

        Returns:
            The verdict on this stamp (see the module docstring for the rules).

        """
        self.received += 1
        if arrival is not None:
            self.last_arrival = arrival
        previous = self.last_stamp
        if previous is None:
            self.last_stamp = stamp
            return StampVerdict.FIRST
        dt = stamp - previous
        if dt == 0.0:
            self.repeated += 1
            return StampVerdict.REPEATED
        self.last_stamp = stamp
        if dt < 0.0:
            self.backwards += 1
            return StampVerdict.BACKWARDS
        if dt > self.pause_limit:
            self.pauses += 1
            return StampVerdict.PAUSE
        period = self._period
        verdict = StampVerdict.OK
        if period is not None and dt > 1.5 * period:
            self.lost += max(0, round(dt / period) - 1)
            verdict = StampVerdict.GAP
        else:  # gaps do not feed the period estimate
            self._intervals.append(dt)
            self._since_update += 1
            if ((period is None and len(self._intervals) >= self._min_intervals)
                    or self._since_update >= self._refresh):
                self._period = statistics.median(self._intervals)
                self._since_update = 0
        return verdict

    def age(self, now: float) -> float | None:
        """Time since the last sample arrived [s, the clock of ``arrival``], None if none did."""
        return None if self.last_arrival is None else now - self.last_arrival

    def summary(self) -> str:
        """One line for a node's summary: received and lost before delivery."""
        counts = self.counts()
        text = f'{counts.received} {self.name} received'
        if counts.lost:
            text += f', {counts.lost} lost before delivery ({100 * counts.loss_fraction():.2f} %)'
        else:
            text += ', none lost before delivery'
        extra = [f'{n} {label}' for n, label in ((counts.repeated, 'repeated'),
                                                 (counts.backwards, 'went back'),
                                                 (counts.pauses, 'pauses'))
                 if n]
        return text + (f' ({", ".join(extra)})' if extra else '')


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class DiagnosticsConfig(ParameterConfig):
    """Thresholds of a node's ``/diagnostics`` status (declared as ``diagnostics.<name>``).

    Each field's unit, range and description are its :func:`~.params.param` schema entry.
    """

    period: float = param(1.0, 's', 'Publishing period of /diagnostics (wall clock).',
                          low=0.05, high=60.0)
    loss_warn: float = param(0.001, '-', 'Fraction of an input\'s samples lost before '
                             'delivery within one period above which the status is WARN.',
                             low=0.0, high=1.0)
    loss_error: float = param(0.05, '-', 'Fraction lost within one period above which the '
                              'status is ERROR (>= loss_warn).', low=0.0, high=1.0)
    timeout_warn: float = param(0.5, 's', 'Time without input after the first sample above '
                                'which the status is WARN (wall clock).', low=0.0,
                                low_open=True, high=3600.0)
    timeout_error: float = param(5.0, 's', 'Time without input above which the status is '
                                 'ERROR (>= timeout_warn).', low=0.0, low_open=True,
                                 high=3600.0)

    def __post_init__(self) -> None:
        """Validate ranges and order (raises ConfigError)."""
        self.validate_schema()
        if self.loss_error < self.loss_warn:
            raise ConfigError(f'loss_error={self.loss_error}: must be >= loss_warn '
                              f'({self.loss_warn})')
        if self.timeout_error < self.timeout_warn:
            raise ConfigError(f'timeout_error={self.timeout_error}: must be >= timeout_warn '
                              f'({self.timeout_warn})')


def input_level(config: DiagnosticsConfig, interval: InputCounts,
                age: float | None) -> tuple[Level, str]:
    """The level and message of one input's status for one diagnostics period.

    Args:
        config: The thresholds.
        interval: The input's counts within the period (:meth:`InputCounts.minus`).
        age: Time since the input's last sample arrived [s], None if none ever did.

    """
    if age is None:
        return Level.WARN, 'no sample received yet'
    if age > config.timeout_error:
        return Level.ERROR, f'no input for {age:.1f} s'
    if age > config.timeout_warn:
        return Level.WARN, f'no input for {age:.1f} s'
    loss = interval.loss_fraction()
    if loss > config.loss_error:
        return Level.ERROR, f'{100 * loss:.1f} % of the samples lost before delivery'
    if loss > config.loss_warn:
        return Level.WARN, f'{100 * loss:.2f} % of the samples lost before delivery'
    if interval.backwards or interval.repeated:
        return Level.WARN, 'stamps repeated or went back'
    return Level.OK, 'receiving'
