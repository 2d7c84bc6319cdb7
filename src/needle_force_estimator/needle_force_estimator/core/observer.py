"""Fast and slow high-gain velocity observers on the insertion joint (001 eq. 1-3).

The fast observer (gains ``fast_gains``) tracks the needle velocity ``v_f``; the slow one
(``slow_gains``) lags it the way the deforming tissue does, and its output ``v_s`` is taken as the
needle-tissue relative velocity that drives the friction model (001, math.md "Velocity
observers").

Sampling: the step ``T`` of eq. 1 is the real stamp difference, so a missing sample is bridged with
the true ``dt`` (a ramp is still tracked exactly). A gap larger than ``reset_gap`` or a stamp going
backwards re-initialises both observers from that sample: ``th = theta``, ``om = 0``, acceleration
filter at rest, output flagged ``reset=True``. A repeated stamp (``dt == 0``) and a non-finite
stamp or position are rejected: :meth:`VelocityObserver.update` returns ``None`` and leaves the
state untouched, so the caller can count and log the drop.

Acceleration: ``a`` is the mean slope, over each step, of ``v_f`` low-pass filtered with a
first-order filter of cutoff ``acceleration_cutoff`` (time constant ``tau = 1/(2 pi f_c)``),
discretised exactly for the real ``dt`` with ``v_f`` held over the step::

    y_i = v_i + (y_{i-1} - v_i) exp(-dt/tau)
    a_i = (y_i - y_{i-1}) / dt = (v_i - y_{i-1}) (1 - exp(-dt/tau)) / dt

It is 0 at constant velocity and exactly the ramp slope on a constant-acceleration input once
settled (no ``dt/tau`` bias, unlike ``(v - y)/tau``).

One implementation of the recurrence (plain module-level scalar ``math`` code) serves both the
per-sample :meth:`VelocityObserver.update` (run as Python: no dispatch overhead) and the batch
:func:`run` (the same source compiled once per machine by numba, cached on disk; see :mod:`.jit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.params import ConfigError, check_hurwitz, check_range

from ..compiled.jit import COMPILED, compile_family
from .observer_config import ObserverConfig, ObserverOutput, ObserverRun

__all__ = [
    'COMPILED',
    'ConfigError',
    'VelocityObserver',
    'psi',
    'run',
    'slow_fast_response',
    'segment_filter',
    'zero_lag',
    'zero_lag_segment',
]


# Status codes returned by the kernel.
_REJECTED = 0
_UPDATED = 1
_RESET = 2


def _hgo_step(
    th: float, om: float, theta: float, dt: float, a1: float, a2: float, eps: float
) -> tuple[float, float]:
    """One step of the discrete high-gain observer, 001 eq. 1, with step ``dt`` [s]."""
    th_new = (eps * th + eps * dt * om + a1 * dt * theta) / (eps + a1 * dt)
    om_new = om + (a2 * dt / eps) * (theta - th_new)
    return th_new, om_new


def _observer_sample(
    th_f: float,
    om_f: float,
    th_s: float,
    om_s: float,
    v_filtered: float,
    last_stamp: float,
    initialized: bool,
    stamp: float,
    theta: float,
    a1f: float,
    a2f: float,
    a1s: float,
    a2s: float,
    eps: float,
    tau: float,
    reset_gap: float,
) -> tuple[int, float, float, float, float, float, float]:
    # Process one joint sample (states in joint units, see module docstring).
    # Returns (status, th_f, om_f, th_s, om_s, v_filtered, acceleration); status 0 =
    # rejected (states returned unchanged), 1 = updated, 2 = reset from this sample.
    if not (math.isfinite(stamp) and math.isfinite(theta)):
        return _REJECTED, th_f, om_f, th_s, om_s, v_filtered, 0.0
    dt = stamp - last_stamp
    if not initialized or dt < 0.0 or dt > reset_gap:
        return _RESET, theta, 0.0, theta, 0.0, 0.0, 0.0
    if dt == 0.0:
        return _REJECTED, th_f, om_f, th_s, om_s, v_filtered, 0.0
    th_f, om_f = _hgo_step(th_f, om_f, theta, dt, a1f, a2f, eps)
    th_s, om_s = _hgo_step(th_s, om_s, theta, dt, a1s, a2s, eps)
    # Exact first-order low-pass of om_f held over the step; a = mean slope of its output.
    gain = -math.expm1(-dt / tau)
    acceleration = (om_f - v_filtered) * gain / dt
    v_filtered = v_filtered + (om_f - v_filtered) * gain
    return _UPDATED, th_f, om_f, th_s, om_s, v_filtered, acceleration


def _observer_kernel(
    stamps: FloatArray,
    positions: FloatArray,
    state: FloatArray,
    gains: FloatArray,
    out: FloatArray,
    flags: npt.NDArray[np.int8],
) -> None:
    # Batch loop over observer_sample. state = [th_f, om_f, th_s, om_s, v_filtered,
    # last_stamp, initialized] (updated in place), gains = [a1f, a2f, a1s, a2s, eps, tau,
    # reset_gap, k], out = (n, 4) position, v_f, v_s, acceleration (SI), flags = status.
    th_f, om_f, th_s, om_s, v_filtered, last_stamp, started = state
    initialized = started != 0.0
    a1f, a2f, a1s, a2s, eps, tau, reset_gap, k = gains
    for i in range(stamps.shape[0]):
        status, th_f, om_f, th_s, om_s, v_filtered, acceleration = _observer_sample(
            th_f, om_f, th_s, om_s, v_filtered, last_stamp, initialized,
            stamps[i], positions[i], a1f, a2f, a1s, a2s, eps, tau, reset_gap,
        )
        flags[i] = status
        if status == _REJECTED:
            out[i, 0] = math.nan
            out[i, 1] = math.nan
            out[i, 2] = math.nan
            out[i, 3] = math.nan
            continue
        last_stamp = stamps[i]
        initialized = True
        out[i, 0] = positions[i] / k
        out[i, 1] = om_f / k
        out[i, 2] = om_s / k
        out[i, 3] = acceleration / k
    state[:] = (th_f, om_f, th_s, om_s, v_filtered, last_stamp, 1.0 if initialized else 0.0)


def _biquad_pass(x: FloatArray, b0: float, b1: float, b2: float, a1: float, a2: float,
                 out: FloatArray) -> None:
    # One forward pass of a biquad (direct form II transposed), started in its steady state
    # for a constant input x[0] (unit DC gain): no start-up transient.
    z2 = (b2 - a2) * x[0]
    z1 = (b1 - a1) * x[0] + z2
    for i in range(x.shape[0]):
        y = b0 * x[i] + z1
        z1 = b1 * x[i] - a1 * y + z2
        z2 = b2 * x[i] - a2 * y
        out[i] = y


def _lowpass_filtfilt(x: FloatArray, cutoff: float, step: float, pad: int,
                      exact_start: bool, exact_end: bool) -> FloatArray:
    # Zero-phase second-order Butterworth low-pass (bilinear transform, cutoff [Hz], sample
    # step [s]) run forward and backward over x. An exact end is extended by odd reflection of
    # pad samples, as scipy.signal.filtfilt does (without its import cost at start-up); an
    # inexact end (a window cut out of a longer run) starts its pass in steady state at its
    # first sample, a transient the caller's margin lets die out (see zero_lag_stream).
    k = math.tan(math.pi * cutoff * step)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    a1 = 2.0 * (k * k - 1.0) * norm
    a2 = (1.0 - math.sqrt(2.0) * k + k * k) * norm
    n = x.shape[0]
    lo = pad if exact_start else 0
    hi = pad if exact_end else 0
    ext = np.empty(n + lo + hi)
    for i in range(lo):
        ext[i] = 2.0 * x[0] - x[pad - i]
    for i in range(hi):
        ext[n + lo + i] = 2.0 * x[n - 1] - x[n - 2 - i]
    ext[lo:lo + n] = x
    forward = np.empty(ext.shape[0])
    _biquad_pass(ext, b0, 2.0 * b0, b0, a1, a2, forward)
    backward = np.empty(ext.shape[0])
    _biquad_pass(forward[::-1].copy(), b0, 2.0 * b0, b0, a1, a2, backward)
    return backward[::-1][lo:lo + n].copy()


_COMPILED = compile_family(globals(), ('_hgo_step', '_observer_sample', '_observer_kernel',
                                       '_biquad_pass', '_lowpass_filtfilt'))
_filtfilt = _COMPILED['_lowpass_filtfilt']
_compiled_kernel = _COMPILED['_observer_kernel']


def warm_up() -> None:
    """Compile (or load from the cache) the batch kernels with short runs."""
    _filtfilt(np.linspace(0.0, 1.0, 32), 10.0, 1e-3, 8, True, True)
    _compiled_kernel(np.array([0.0, 1e-3]), np.array([0.0, 1e-6]), np.zeros(7),
                     np.array([40.0, 400.0, 9.0, 20.25, 1.0, 0.008, 0.05, 1.0]),
                     np.empty((2, 4)), np.empty(2, np.int8))


class VelocityObserver:
    """Fast and slow high-gain observers on one joint, fed sample by sample or in batches.

    Args:
        config: Observer parameters.

    """

    def __init__(self, config: ObserverConfig | None = None) -> None:
        """Create an observer waiting for its first sample."""
        self._config = config if config is not None else ObserverConfig()
        cfg = self._config
        self._a1f, self._a2f = cfg.fast_gains
        self._a1s, self._a2s = cfg.slow_gains
        self._eps = cfg.epsilon
        self._tau = cfg.acceleration_time_constant
        self._gap = cfg.reset_gap
        self._k = cfg.joint_scale
        self.reset()

    @property
    def config(self) -> ObserverConfig:
        """The observer's parameters."""
        return self._config

    @property
    def initialized(self) -> bool:
        """Whether a sample has initialised the observers since construction or reset()."""
        return self._initialized

    @property
    def last_stamp(self) -> float:
        """Stamp [s] of the last accepted sample (NaN before the first one)."""
        return self._last_stamp if self._initialized else math.nan

    def reset(self) -> None:
        """Forget the state; the next sample re-initialises the observers."""
        self._th_f = 0.0
        self._om_f = 0.0
        self._th_s = 0.0
        self._om_s = 0.0
        self._v_filtered = 0.0
        self._last_stamp = 0.0
        self._initialized = False

    def update(self, stamp: float, position_joint: float) -> ObserverOutput | None:
        """Process one joint sample.

        Args:
            stamp: Sample time [s] (the joint state's header stamp).
            position_joint: Joint position (joint units; m for the prismatic insertion joint).

        Returns:
            The estimates, or ``None`` if the sample was rejected (non-finite stamp or position,
            or a repeated stamp); a rejected sample leaves the state untouched.

        """
        status, th_f, om_f, th_s, om_s, v_filtered, acceleration = _observer_sample(
            self._th_f, self._om_f, self._th_s, self._om_s, self._v_filtered,
            self._last_stamp, self._initialized, stamp, position_joint,
            self._a1f, self._a2f, self._a1s, self._a2s, self._eps, self._tau, self._gap,
        )
        if status == _REJECTED:
            return None
        self._th_f = th_f
        self._om_f = om_f
        self._th_s = th_s
        self._om_s = om_s
        self._v_filtered = v_filtered
        self._last_stamp = stamp
        self._initialized = True
        k = self._k
        return ObserverOutput(
            position_joint / k, om_f / k, om_s / k, acceleration / k, status == _RESET
        )

    def process(
        self, stamps: npt.ArrayLike, positions_joint: npt.ArrayLike
    ) -> ObserverRun:
        """Process a batch of samples, continuing from (and updating) the current state.

        Runs the same recurrence as :meth:`update`; results are identical sample by sample.

        Args:
            stamps: Sample times [s], shape (n,).
            positions_joint: Joint positions, shape (n,).

        Returns:
            Arrays of estimates; rejected samples have ``valid=False`` and NaN estimates.

        Raises:
            ConfigError: If the two inputs do not have the same 1-D shape.

        """
        stamp_array = np.ascontiguousarray(stamps, dtype=np.float64)
        position_array = np.ascontiguousarray(positions_joint, dtype=np.float64)
        if stamp_array.ndim != 1 or stamp_array.shape != position_array.shape:
            raise ConfigError(
                f'stamps and positions must be 1-D arrays of one length, got shapes '
                f'{stamp_array.shape} and {position_array.shape}'
            )
        state = np.array(
            [self._th_f, self._om_f, self._th_s, self._om_s, self._v_filtered,
             self._last_stamp, 1.0 if self._initialized else 0.0],
            dtype=np.float64,
        )
        gains = np.array(
            [self._a1f, self._a2f, self._a1s, self._a2s, self._eps, self._tau, self._gap,
             self._k],
            dtype=np.float64,
        )
        n = stamp_array.shape[0]
        out = np.empty((n, 4), dtype=np.float64)
        flags = np.empty(n, dtype=np.int8)
        _compiled_kernel(stamp_array, position_array, state, gains, out, flags)
        self._th_f, self._om_f, self._th_s, self._om_s, self._v_filtered = (
            float(value) for value in state[:5]
        )
        self._last_stamp = float(state[5])
        self._initialized = bool(state[6] != 0.0)
        return ObserverRun(
            position=out[:, 0].copy(),
            velocity_fast=out[:, 1].copy(),
            velocity_slow=out[:, 2].copy(),
            acceleration=out[:, 3].copy(),
            reset=flags == _RESET,
            valid=flags != _REJECTED,
        )


def run(
    stamps: npt.ArrayLike, positions_joint: npt.ArrayLike, config: ObserverConfig | None = None
) -> ObserverRun:
    """Run a fresh observer over a whole recording (batch version of :meth:`~.update`).

    Args:
        stamps: Sample times [s], shape (n,).
        positions_joint: Joint positions, shape (n,).
        config: Observer parameters (defaults if omitted).

    Returns:
        Arrays of estimates, identical to calling :meth:`VelocityObserver.update` per sample.

    """
    return VelocityObserver(config).process(stamps, positions_joint)


#: A segment's filter step is the median of its first steps, this many (all of a shorter one):
#: known a second (at 1 kHz) into the segment, so a stream (:mod:`.zero_lag_stream`) fixes it
#: as the whole-recording run does.
STEP_SAMPLES = 1024


class SegmentFilter(NamedTuple):
    """The zero-lag filters of one segment between observer resets."""

    step: float
    pad: int
    velocity_cutoff: float
    acceleration_cutoff: float


def _median(values: FloatArray) -> float:
    # np.median's value (NaN if any value is NaN) without its first call's import of numpy.ma
    # (~10 ms of a fresh process, a sixth of process_bag on a short bag)
    n = values.shape[0]
    half = n // 2
    part = np.partition(values, (half - 1, half, n - 1))
    if math.isnan(part[-1]):
        return math.nan
    return float(part[half]) if n % 2 else float((part[half - 1] + part[half]) / 2.0)


def segment_filter(stamps: FloatArray, length: int, config: ObserverConfig
                   ) -> SegmentFilter | None:
    """The segment's filters from its first ``STEP_SAMPLES + 1`` stamps and its length.

    Returns None for a segment too short to filter (under 16 samples) or sampled too slowly for
    the cutoff: it keeps the causal values.
    """
    if length < 16:
        return None
    step = _median(np.diff(stamps[:STEP_SAMPLES + 1]))
    nyquist = 0.5 / step
    if not config.zero_lag_cutoff < nyquist:
        return None
    pad = min(length - 2, int(3.0 / (config.zero_lag_cutoff * step)) + 1)
    return SegmentFilter(step, pad, config.zero_lag_cutoff,
                         min(config.acceleration_cutoff, 0.9 * nyquist))


def zero_lag_segment(stamps: FloatArray, positions: FloatArray, filters: SegmentFilter,
                     exact_start: bool = True, exact_end: bool = True
                     ) -> tuple[FloatArray, FloatArray]:
    """Zero-lag velocity and acceleration over (a window of) one segment [s, m -> m/s, m/s^2].

    ``exact_start`` / ``exact_end``: the window begins / ends where the segment does (else it
    was cut out of it, and its values near that end are a transient).
    """
    v = _filtfilt(np.gradient(positions, stamps), filters.velocity_cutoff, filters.step,
                  filters.pad, exact_start, exact_end)
    a = _filtfilt(np.gradient(v, stamps), filters.acceleration_cutoff, filters.step,
                  filters.pad, exact_start, exact_end)
    return v, a


def zero_lag(
    stamps: npt.ArrayLike, positions_joint: npt.ArrayLike, config: ObserverConfig | None = None
) -> ObserverRun:
    """Offline observer run with zero-lag needle velocity and acceleration (non-causal).

    As :func:`run` (same validity, resets and slow velocity), with ``velocity_fast`` the central
    difference of the positions and ``acceleration`` the central difference of that velocity,
    each filtered forward and backward (as ``scipy.signal.filtfilt``) by a second-order
    Butterworth low-pass (``zero_lag_cutoff`` for the velocity, ``acceleration_cutoff`` for the
    acceleration) at the median of the segment's first ``STEP_SAMPLES`` steps: zero phase, so
    no lag at reversals and stops. Each stretch between observer resets (gaps longer than
    ``reset_gap``) is filtered on its own; one too short to filter keeps the causal values.
    :class:`.zero_lag_stream.ZeroLagStream` gives the same values piece by piece.

    Args:
        stamps: Sample times [s], shape (n,).
        positions_joint: Joint positions, shape (n,).
        config: Observer parameters (defaults if omitted).

    Returns:
        Arrays of estimates, one entry per input sample.

    """
    cfg = config if config is not None else ObserverConfig()
    causal = run(stamps, positions_joint, cfg)
    stamp_array = np.asarray(stamps, dtype=np.float64)
    ok = np.flatnonzero(causal.valid)
    velocity = causal.velocity_fast.copy()
    acceleration = causal.acceleration.copy()
    starts = [*np.flatnonzero(causal.reset[ok]).tolist(), ok.size]
    for begin, end in zip(starts[:-1], starts[1:], strict=True):
        rows = ok[begin:end]
        t = stamp_array[rows]
        filters = segment_filter(t, rows.size, cfg)
        if filters is not None:
            velocity[rows], acceleration[rows] = zero_lag_segment(t, causal.position[rows],
                                                                  filters)
    return causal._replace(velocity_fast=velocity, acceleration=acceleration)


def psi(
    z: complex | npt.ArrayLike,
    a1: float,
    a2: float,
    sample_time: float,
    *,
    epsilon: float = 1.0,
) -> Any:
    """Transfer function from joint position to velocity estimate, 001 eq. 2.

    ``Psi(z) = a2 T z (z - 1) / ((eps + a1 T) z^2 + (a2 T^2 - a1 T - 2 eps) z + eps)``

    Args:
        z: Point(s) of the complex plane.
        a1: Observer gain a1 [1/s].
        a2: Observer gain a2 [1/s^2].
        sample_time: T [s].
        epsilon: eps [-].

    Returns:
        Psi(z), complex (an array for array input) [1/s].

    """
    t = sample_time
    zz = np.asarray(z, dtype=np.complex128)
    value = (a2 * t * zz * (zz - 1.0)) / (
        (epsilon + a1 * t) * zz**2 + (a2 * t**2 - a1 * t - 2.0 * epsilon) * zz + epsilon
    )
    return complex(value) if value.ndim == 0 else value


def slow_fast_response(
    frequency_hz: float | npt.ArrayLike,
    sample_time: float,
    fast_gains: Sequence[float],
    slow_gains: Sequence[float],
    *,
    epsilon: float = 1.0,
) -> tuple[Any, Any]:
    """Frequency response of ``H(z) = Psi(z; slow) / Psi(z; fast)`` (001 eq. 3).

    H is the lag the slow observer adds to the needle velocity, evaluated at
    ``z = exp(j 2 pi f T)``. The paper's "attenuation" is ``1 - |H|`` and its "phase delay"
    is ``-arg H``.

    Args:
        frequency_hz: Frequency f [Hz] (scalar or array).
        sample_time: T [s].
        fast_gains: ``[a1, a2]`` of the fast observer.
        slow_gains: ``[a1, a2]`` of the slow observer.
        epsilon: eps [-].

    Returns:
        ``(|H|, arg H [rad])``; floats for scalar input, arrays otherwise. arg H < 0 is a lag.

    Raises:
        ConfigError: For non-Hurwitz gains or a non-positive sample time.

    """
    a1f, a2f = check_hurwitz('fast_gains', fast_gains)
    a1s, a2s = check_hurwitz('slow_gains', slow_gains)
    t = check_range('sample_time', sample_time, greater_than=0.0)
    frequency = np.asarray(frequency_hz, dtype=np.float64)
    z = np.exp(1j * 2.0 * np.pi * frequency * t)
    h = np.asarray(psi(z, a1s, a2s, t, epsilon=epsilon)) / np.asarray(
        psi(z, a1f, a2f, t, epsilon=epsilon)
    )
    magnitude = np.abs(h)
    phase = np.angle(h)
    if magnitude.ndim == 0:
        return float(magnitude), float(phase)
    return magnitude, phase
