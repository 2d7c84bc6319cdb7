"""The zero-lag velocity (:func:`observer.zero_lag`) piece by piece, in bounded memory.

A forward-backward filter needs the future of each sample, but not much of it: a transient
started ``settle`` samples away has decayed below 1e-20 of the signal (the biquad's pole radius
``r`` to that power). So each segment between observer resets is filtered in overlapping
windows: a window reaches ``margin`` samples (the velocity and the acceleration filters'
``settle`` added, as the acceleration filters the filtered velocity) before the first sample it
gives and after the last one, and where it is cut out of the segment its passes start in steady
state (:func:`observer._lowpass_filtfilt`). Where the window meets the segment's start or end
it is padded as the whole-recording filter is; a sample is given out once ``margin`` later
samples of its segment are in (in windows of at least ``margin`` samples, so each sample is
filtered at most three times), or when its segment ends (a reset, or :meth:`finish`). The
values equal the whole-recording ones to rounding (``test_zero_lag_stream``); the causal columns
(position, slow velocity, reset, validity) are the observer's, bit for bit.

A segment's filter step and padding are fixed once it has ``STEP_SAMPLES + 1`` samples and at
least the padding's, or when it ends (:func:`observer.segment_filter`); until then its samples
wait. Memory holds a segment's last ``margin`` samples plus what waits.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from ..core.observer import (
    STEP_SAMPLES,
    SegmentFilter,
    VelocityObserver,
    segment_filter,
    zero_lag_segment,
)
from ..core.observer_config import ObserverConfig, ObserverRun

#: Relative size to which a filter's start-up transient decays within its settle length.
SETTLED = 1e-20


def settle(cutoff: float, step: float) -> int:
    """Samples after which the low-pass's transient is below ``SETTLED`` (pole radius^n)."""
    k = math.tan(math.pi * cutoff * step)
    radius = math.sqrt((1.0 - math.sqrt(2.0) * k + k * k) / (1.0 + math.sqrt(2.0) * k + k * k))
    return int(math.ceil(math.log(SETTLED) / math.log(radius))) + 8


def _empty_run() -> ObserverRun:
    return ObserverRun(*(np.empty(0) for _ in range(4)), np.empty(0, dtype=bool),
                       np.empty(0, dtype=bool))


def _concat(a: ObserverRun, b: ObserverRun) -> ObserverRun:
    return ObserverRun(*(np.concatenate([x, y]) for x, y in zip(a, b, strict=True)))


class ZeroLagStream:
    """:func:`observer.zero_lag` over a recording that arrives in pieces.

    Args:
        config: Observer parameters.

    """

    def __init__(self, config: ObserverConfig) -> None:
        self._cfg = config
        self._observer = VelocityObserver(config)
        self._pending = _empty_run()  # rows not given out yet (valid or not), in order
        # The open segment: its kept stamps and positions, from segment index _base on.
        self._t = np.empty(0)
        self._p = np.empty(0)
        self._base = 0
        self._length = 0  # its samples so far
        self._done = 0  # its samples whose zero-lag values are final
        self._rows = np.empty(0, dtype=np.int64)  # pending row of each not-final sample
        self._first_t = np.empty(0)  # its first STEP_SAMPLES + 1 stamps
        self._filters: SegmentFilter | None = None
        self._decided = False
        self._margin = 0

    @property
    def waiting(self) -> int:
        """Samples in, not yet given out."""
        return int(self._pending.valid.shape[0])

    def process(self, stamps: npt.ArrayLike, positions_joint: npt.ArrayLike) -> ObserverRun:
        """Add the next samples; returns the rows now final (the first ones waiting, in order).

        Raises:
            ConfigError: If the two inputs do not have the same 1-D shape.

        """
        t = np.ascontiguousarray(stamps, dtype=np.float64)
        causal = self._observer.process(t, positions_joint)
        offset = self.waiting
        self._pending = _concat(self._pending, causal)
        ok = np.flatnonzero(causal.valid)
        cuts = [0, *np.flatnonzero(causal.reset[ok]).tolist(), ok.size]
        for begin, end in zip(cuts[:-1], cuts[1:], strict=True):
            if begin == end:
                continue
            if causal.reset[ok[begin]]:
                self._close()
                self._open()
            rows = ok[begin:end]
            self._append(t[rows], causal.position[rows], rows + offset)
        self._advance()
        return self._give()

    def finish(self) -> ObserverRun:
        """The recording ended: every waiting row."""
        self._close()
        out = self._pending
        self._pending = _empty_run()
        return out

    # --- the open segment -------------------------------------------------------------------

    def _open(self) -> None:
        self._t, self._p = np.empty(0), np.empty(0)
        self._base = self._length = self._done = 0
        self._rows = np.empty(0, dtype=np.int64)
        self._first_t = np.empty(0)
        self._filters, self._decided = None, False

    def _append(self, t: FloatArray, p: FloatArray, rows: npt.NDArray[np.int64]) -> None:
        self._t = np.concatenate([self._t, t])
        self._p = np.concatenate([self._p, p])
        self._rows = np.concatenate([self._rows, rows])
        self._length += t.shape[0]
        if self._first_t.shape[0] <= STEP_SAMPLES:
            self._first_t = np.concatenate([self._first_t, t[:STEP_SAMPLES + 1]])

    def _decide(self, length: int) -> None:
        self._filters = segment_filter(self._first_t, length, self._cfg)
        self._decided = True
        f = self._filters
        self._margin = 0 if f is None else (settle(f.velocity_cutoff, f.step)
                                            + settle(f.acceleration_cutoff, f.step) + 4)

    def _advance(self) -> None:
        """Give the open segment's samples that have ``margin`` later ones their values."""
        if not self._decided:
            if self._length <= STEP_SAMPLES:
                return
            full = segment_filter(self._first_t, 1 << 62, self._cfg)
            if full is not None and self._length < full.pad + 2:
                return
            self._decide(self._length)
        if self._length - 2 * self._margin >= self._done:  # a window gives at least its margins
            self._fill(self._length - self._margin, exact_end=False)

    def _close(self) -> None:
        """The open segment ended: all its samples get their values."""
        if self._length == 0:
            return
        if not self._decided:
            self._decide(self._length)
        self._fill(self._length, exact_end=True)
        self._open()

    def _fill(self, upto: int, *, exact_end: bool) -> None:
        start = self._done
        if upto <= start:
            return
        count = upto - start
        if self._filters is not None:
            lo = max(0, start - self._margin)  # segment index where the window begins
            w0 = lo - self._base
            v, a = zero_lag_segment(self._t[w0:], self._p[w0:], self._filters,
                                    exact_start=lo == 0, exact_end=exact_end)
            rows = self._rows[:count]
            self._pending.velocity_fast[rows] = v[start - lo:upto - lo]
            self._pending.acceleration[rows] = a[start - lo:upto - lo]
        self._done = upto
        self._rows = self._rows[count:]
        keep = max(0, upto - self._margin)  # the next window reaches back to here
        cut = keep - self._base
        if cut > 0:
            self._t, self._p = self._t[cut:], self._p[cut:]
            self._base = keep

    def _give(self) -> ObserverRun:
        """The waiting rows up to the first one whose value is not final."""
        count = int(self._rows[0]) if self._rows.size else self.waiting
        out = ObserverRun(*(column[:count] for column in self._pending))
        self._pending = ObserverRun(*(column[count:] for column in self._pending))
        self._rows = self._rows - count
        return out
