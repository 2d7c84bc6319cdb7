"""Tip cutting force from the axial wrench, the velocity estimate and the friction estimate.

For every wrench sample (math.md, Conventions)::

    F_int = (force.z - bias) - m*a        # interaction force: Newton on the needle assembly
    F_c   = F_int - F_f                   # cutting force: interaction minus shaft friction

with ``a`` and ``F_f`` interpolated to the wrench stamp. ``F_c`` is reported in every phase (it is
the estimate), but it only means a cutting force while the tip advances into uncut tissue
(``PHASE_CUTTING``); in the other phases it should be ~0 and what remains is model error (and,
while ``PHASE_DEFORMING``, the surface deformation force before rupture).

The estimate alignment lives in :mod:`estimate_buffer` (:class:`EstimateBuffer`: the
velocity/friction estimates at a wrench stamp, with a status; re-exported here). This module is
the per-wrench-sample physics, :class:`CuttingEstimator`: F/T bias tare, ``F_int``, ``F_c``,
phase classification, puncture detection and the deepest point reached.

:func:`run` applies the same two objects to whole arrays (offline processing), so offline and live
results are the same code.

Puncture detection (003 sec. 4.3: "the point at which the force suddenly drops after rising"; a
puncture event is "a rise in the force and then a sudden drop", 003 Fig. 11 and 16): ``F_int`` is
smoothed with a moving average of ``puncture_smoothing`` samples; while the tip advances into
uncut tissue the detector tracks the trough (running minimum) since the contact start or the last
puncture and the peak since that trough. A puncture is declared when the peak has risen at least
``puncture_min_force`` above the trough and the force has dropped at least ``puncture_drop`` below
its maximum over the last ``puncture_window`` seconds, while the needle still advances at no less
than ``puncture_speed_ratio`` times its speed at that maximum and has covered at least that share
of the way since it (a drop caused by the needle stopping is not a puncture, though a lagging
velocity estimate still says "advancing"). Any motion other than advancing into uncut tissue
disarms the detector; it re-arms with a new trough.

Beyond 003 (off at the default ``puncture_step`` 0, on in the suite's presets): a rupture
is a discontinuity, so with the same rise and speed conditions the first puncture (the surface)
is also declared on the sample where the unsmoothed ``force.z - m a`` departs from the line
through its last two samples by at least ``puncture_step``, either way, after a rise of at least
``puncture_min_force`` (before that sample: a step up would otherwise make its own rise, as where
the simulator's tip meets the front of an old track again, +0.9 N in one sample in
bags/prediction_solid at 0.725 s; the sample after a step, which departs from the line through
the step by about the step again, is no step). The force need not drop:
where the tip has pressed the surface down, the surface springs back along the shaft as it
ruptures and the friction that takes over can exceed the tip load that let go (a fresh Gellan
surface: +0.20 N in one sample). The drop rule then needs the friction to relax first (35 ms in
bags/velocity_modulated); the step rule fires on the rupture's own sample, where the friction
estimator's detected contact mode needs it. The bias does not enter the step (a tare between two
samples is no step). Inside the tissue a step is no sign of a rupture (a tissue body letting go
of the shaft steps the friction up by 0.2 N in bags/insert_12mm_s at 4.19 s), so later
punctures keep the drop rule alone. On the rupture's sample found by the step rule, if the
friction estimate had no shaft contact (the detected contact mode learns the entry from this
very sample), the tip force is at most the previous sample's: a rupture lets go of the tip load,
and the rest of the step is the shaft's friction, which the output's friction then carries
(velocity_modulated live: 0.571 -> 0.367 N error on that sample).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.params import ConfigError, ParameterConfig, param

from . import cutting_kernel as _ck
from .estimate_buffer import (
    _ACCELERATION,
    _CONTACT_LENGTH,
    _FRICTION,
    _N_VALUES,
    _POSITION,
    _VELOCITY_FAST,
    Estimate,
    EstimateBuffer,
    EstimateColumns,
    EstimateStatus,
    _interpolated,
    _pushed,
)
from .friction_kernels import MIN_CONTACT_LENGTH

__all__ = [
    'ConfigError',
    'CuttingConfig',
    'CuttingError',
    'CuttingEstimator',
    'CuttingOutput',
    'CuttingSeries',
    'Estimate',
    'EstimateBuffer',
    'EstimateStatus',
    'Phase',
    'run',
]

FloatArray = npt.NDArray[np.float64]

#: The contact onset is where the smoothed force was still within this fraction of
#: ``puncture_min_force`` above its trough (20 mN at the default 0.2 N: above the smoothed noise).
ONSET_FRACTION = 0.1


class CuttingError(ValueError):
    """A cutting-core call was made in a state that does not allow it."""


class Phase(IntEnum):
    """Insertion phase; the values are ``needle_msgs/CuttingForce`` ``PHASE_*`` constants."""

    OUTSIDE = 0
    DEFORMING = 1
    CUTTING = 2
    SLIDING = 3
    RETRACTING = 4
    STOPPED = 5


@dataclass(frozen=True)
class CuttingConfig(ParameterConfig):
    """Parameters of the cutting estimator node (``cutting_estimator``); SI units.

    Each field's unit, range and description are its :func:`~.params.param` schema entry
    (``CuttingConfig.schema()``; tabulated in ``docs/parameters.md``).
    """

    mass: float = param(0.044058, 'kg', 'Mass m of the needle assembly beyond the F/T sensor '
                        '(needle + holder); 0.044058 (18 GA, needle A) and 0.013128 (22 GA, '
                        'needle B) in the presets (002).', low=0.0, high=10.0, low_open=True)
    tare_samples: int = param(50, 'samples', 'force.z samples averaged into the F/T bias, at '
                              'start and on every ~/tare request; 0 = no automatic tare at '
                              'start.', low=0)
    tare_max_velocity: float = param(1e-3, 'm/s', 'A sample counts for the tare only while '
                                     '|v_f| is at most this (and the tip is outside the tissue).',
                                     low=0.0)
    tare_max_force: float = param(0.05, 'N', 'Largest deviation of a tare sample from the mean '
                                  'so far; a larger one restarts the tare.', low=0.0,
                                  low_open=True)
    max_wait: float = param(0.02, 's', 'How long past its stamp a wrench sample may wait for '
                            'an estimate at or after that stamp.', low=0.0, high=1.0)
    max_estimate_age: float = param(0.05, 's', 'An estimate further than this from the wrench '
                                    'stamp is stale.', low=0.0, high=10.0, low_open=True)
    entry_position: float = param(0.0, 'm', 'Insertion position at which the tip reaches the '
                                  'tissue surface; tip_depth = position - entry_position.')
    stop_velocity: float = param(2e-4, 'm/s', '|v_f| at or below this is "stopped".',
                                 low=0.0, low_open=True)
    track_tolerance: float = param(5e-5, 'm', 'The tip counts as advancing into uncut tissue '
                                   'while tip_depth >= max_depth - track_tolerance.', low=0.0)
    puncture_min_force: float = param(0.2, 'N', 'Rise of the smoothed F_int above its trough '
                                      'needed before a drop can be a puncture.', low=0.0,
                                      low_open=True)
    puncture_drop: float = param(0.1, 'N', 'Drop below the recent maximum that makes a '
                                 'puncture.', low=0.0, low_open=True)
    puncture_window: float = param(0.05, 's', 'The drop must happen within this time of the '
                                   'maximum.', low=0.0, low_open=True)
    puncture_smoothing: int = param(5, 'samples', 'Length of the moving average on F_int used '
                                    'by the puncture detector.', low=1, high=10000)
    puncture_speed_ratio: float = param(0.7, '-', 'At the drop the needle must still advance at '
                                        'least this fraction of its speed at the maximum.',
                                        low=0.0, high=1.0)
    puncture_step: float = param(0.0, 'N', 'The first puncture (the surface) also where the '
                                 'unsmoothed force.z - m a departs from the line through its '
                                 'last two samples by at least this, up or down, after the '
                                 'rise the drop needs and at its speed (not on the sample '
                                 'after such a step); there, if the friction had no shaft '
                                 'contact yet, the tip force is held at most at the previous '
                                 "sample's; 0 = off (003: the drop only).", low=0.0)
    buffer_capacity: int = param(1000, 'rows', 'Rows of the estimate ring buffer (1000 = 1 s '
                                 'of 1 kHz estimates); read-only at run time.', low=2,
                                 high=10_000_000)
    stamp_tolerance: float = param(1e-6, 's', 'Two stamps closer than this are the same stamp.',
                                   low=0.0, high=1e-3)
    force_range: float = param(9.0, 'N', "The F/T sensor's calibrated force range (ATI SI-9: "
                               '9 N, the simulated sensor\'s): a force.z reading at or beyond '
                               'it is saturated (or garbage, e.g. 1e9 N) and is dropped, '
                               'counted, like a non-finite one.', low=0.0, low_open=True)

    def __post_init__(self) -> None:
        """Validate and normalise every field (raises ConfigError)."""
        self.validate_schema()


def saturated(force_z: float, force_range: float) -> bool:
    """True when a force.z reading [N] is at or beyond the sensor's range (not a measurement)."""
    return abs(force_z) >= force_range


def drop_saturated(force_z: npt.ArrayLike, force_range: float) -> FloatArray:
    """force.z [N] with saturated readings replaced by NaN: every path drops them as non-finite."""
    values = np.asarray(force_z, dtype=np.float64)
    return np.where(np.abs(values) >= force_range, np.nan, values)


class CuttingOutput(NamedTuple):
    """One cutting-force sample: the ``needle_msgs/CuttingForce`` fields except the header.

    Attributes:
        cutting_force: F_c = F_int - F_f [N] (~0 outside PHASE_CUTTING).
        interaction_force: F_int = (force.z - bias) - m*a [N].
        inertial_force: m*a [N].
        friction_force: F_f [N] used.
        phase: Insertion phase.
        tip_depth: position - entry_position [m]; negative outside.
        max_depth: Deepest tip depth so far [m] (>= 0; tissue beyond it is uncut).
        puncture_detected: True on the sample at which a puncture was detected.
        puncture_count: Punctures detected since start (or :meth:`CuttingEstimator.reset`).
        estimate_age: Age of the newest estimate used [s] (see :class:`Estimate`).
        estimate_stale: True when the estimate was stale.

    """

    cutting_force: float
    interaction_force: float
    inertial_force: float
    friction_force: float
    phase: Phase
    tip_depth: float
    max_depth: float
    puncture_detected: bool
    puncture_count: int
    estimate_age: float
    estimate_stale: bool


class CuttingEstimator:
    """Per-wrench-sample cutting-force estimator (tare, F_int, F_c, phase, punctures).

    Order of work per sample: tare (raw ``force.z``), ``F_int = (force.z - bias) - m*a``,
    ``F_c = F_int - F_f``, puncture detection, phase, then ``max_depth``. Phase rules, first
    match wins (``v`` = v_f, ``uncut`` = ``tip_depth >= max_depth - track_tolerance`` with the
    ``max_depth`` before this sample):

    1. OUTSIDE: ``tip_depth < 0``.
    2. DEFORMING: inside and no puncture detected yet (whatever the motion: the surface is
       deformed, not cut).
    3. RETRACTING: ``v < -stop_velocity``.
    4. STOPPED: ``|v| <= stop_velocity``.
    5. CUTTING: advancing into uncut tissue.
    6. SLIDING: advancing along the existing track (friction only: 002, 003).

    The punctured surface and ``max_depth`` persist when the needle leaves the tissue (the
    track is still there), until :meth:`reset`.

    Attributes:
        entry_detected_position: Insertion position [m] at which the force began the rise that
            ended in the first puncture, i.e. where the tip met the tissue surface (the last
            sample within ``ONSET_FRACTION * puncture_min_force`` of the trough), or None
            before the first puncture. The friction estimator's "detected" contact mode takes
            the entry from it: the shaft is in contact from there once the surface ruptured.
        puncture_positions: Positions [m] of all punctures detected, in order.

    """

    entry_detected_position: float | None
    puncture_positions: list[float]
    _last_stamp: float
    _bias: float
    _bias_samples: int
    _tare_target: int
    _tare_sum: float
    _tare_count: int
    _max_depth: float
    _surface_punctured: bool
    _puncture_count: int
    _smoothing_count: int
    _smoothing_next: int
    _armed: bool
    _trough: float
    _peak: float
    _steps: tuple[float, float, float, float, float]

    def __init__(self, config: CuttingConfig | None = None) -> None:
        """Create an estimator.

        Args:
            config: Parameters; defaults when None.

        """
        self._config = config if config is not None else CuttingConfig()
        self._smoothing = np.zeros(self._config.puncture_smoothing)
        self._recent: deque[tuple[float, float, float, float]] = deque()
        self.reset()

    @property
    def config(self) -> CuttingConfig:
        """The parameters."""
        return self._config

    def reconfigure(self, config: CuttingConfig) -> None:
        """Apply new parameters, keeping the bias, the cut track and the puncture history.

        A pending tare keeps its samples (its target becomes the new ``tare_samples`` if it was
        the automatic one); the detector's moving average restarts if its length changed.

        Args:
            config: The new parameters.

        """
        old = self._config
        self._config = config
        if self._tare_target == old.tare_samples and self._tare_target > 0:
            self._tare_target = config.tare_samples
            if self._tare_target > 0 and self._tare_count >= self._tare_target:
                self._finish_tare()
        if config.puncture_smoothing != old.puncture_smoothing:
            self._smoothing = np.zeros(config.puncture_smoothing)
            self._smoothing_count = 0
            self._smoothing_next = 0
        self._disarm()

    def reset(self) -> None:
        """Return to the initial state (no bias, no puncture, no depth; automatic tare armed)."""
        self._last_stamp = -math.inf
        self._bias = 0.0
        self._bias_samples = 0
        self._tare_target = self._config.tare_samples
        self._tare_sum = 0.0
        self._tare_count = 0
        self._max_depth = 0.0
        self._surface_punctured = False
        self._puncture_count = 0
        self.entry_detected_position = None
        self.puncture_positions = []
        self._smoothing[:] = 0.0
        self._smoothing_count = 0
        self._smoothing_next = 0
        self._steps = (math.nan, math.nan, math.nan, math.nan, math.nan)
        self._last_tip = math.nan  # the previous output's tip force (the rupture sample's bound)
        self._disarm()

    def _disarm(self, keep_rise: bool = False) -> None:
        """Stop detecting; ``keep_rise``: keep the trough, peak and onset of the rise so far.

        Before the first puncture a pause or a backward stroke (a velocity-modulated insertion)
        keeps them: the tissue is still pressed from the same contact onset, which is the entry.
        """
        self._armed = False
        if not keep_rise:
            self._trough = math.inf
            self._peak = -math.inf
            self._onset_position = math.nan
        self._recent.clear()

    # --- tare -------------------------------------------------------------------------------

    @property
    def bias(self) -> float:
        """F/T bias [N] subtracted from ``force.z`` (0 until a tare completes)."""
        return self._bias

    @property
    def bias_samples(self) -> int:
        """Number of samples averaged into the current bias (0: never tared)."""
        return self._bias_samples

    @property
    def tare_pending(self) -> bool:
        """True while a tare is collecting samples."""
        return self._tare_target > 0

    def tare(self, *, samples: int | None = None) -> int:
        """Restart the tare: average the next qualifying samples into a new bias.

        A sample qualifies while the tip is outside (``tip_depth < 0``), ``|v_f| <=
        tare_max_velocity`` and the estimate is not stale; the previous bias stays in use until the
        new one is complete. If the tip enters the tissue before enough samples were taken, the
        mean of those taken is used; a tare requested with the tip inside waits until it is out.

        Args:
            samples: Number of samples to average; ``tare_samples`` when None.

        Returns:
            The number of samples the tare will average.

        Raises:
            CuttingError: If the number is < 1 (``tare_samples`` = 0 and no ``samples`` given).

        """
        target = self._config.tare_samples if samples is None else int(samples)
        if target < 1:
            raise CuttingError(f'tare of {target} samples: must be >= 1 (tare_samples or samples)')
        self._tare_target = target
        self._tare_sum = 0.0
        self._tare_count = 0
        return target

    def _collect_tare(
        self, force_z: float, tip_depth: float, velocity: float, stale: bool
    ) -> None:
        """Feed one sample to a pending tare (the raw ``force.z``)."""
        if tip_depth >= 0.0:
            if self._tare_count > 0:  # entered the tissue before the tare was complete
                self._finish_tare()
            return
        if stale or abs(velocity) > self._config.tare_max_velocity:
            return
        if self._tare_count and abs(force_z - self._tare_sum / self._tare_count) > (
            self._config.tare_max_force
        ):
            self._tare_sum = 0.0  # something pushed on the needle: start over
            self._tare_count = 0
        self._tare_sum += force_z
        self._tare_count += 1
        if self._tare_count >= self._tare_target:
            self._finish_tare()

    def _finish_tare(self) -> None:
        self._bias = self._tare_sum / self._tare_count
        self._bias_samples = self._tare_count
        self._tare_target = 0
        self._tare_sum = 0.0
        self._tare_count = 0

    # --- state ------------------------------------------------------------------------------

    @property
    def max_depth(self) -> float:
        """Deepest tip depth reached so far [m] (starts at 0, the surface)."""
        return self._max_depth

    @property
    def surface_punctured(self) -> bool:
        """True once the first puncture (the surface rupture) was detected."""
        return self._surface_punctured

    @property
    def puncture_count(self) -> int:
        """Number of punctures detected."""
        return self._puncture_count

    # --- per sample -------------------------------------------------------------------------

    def _smooth(self, value: float) -> float:
        """Return the moving average of the last ``puncture_smoothing`` interaction forces."""
        size = self._smoothing.shape[0]
        self._smoothing[self._smoothing_next] = value
        self._smoothing_next = (self._smoothing_next + 1) % size
        self._smoothing_count = min(self._smoothing_count + 1, size)
        return float(self._smoothing[: self._smoothing_count].sum()) / self._smoothing_count

    def _step(self, stamp: float, unbiased: float) -> float:
        """Departure [N] of ``unbiased`` (force.z - m a) from the line through the last two.

        NaN until two samples are known, and on the sample after a departure of at least
        ``puncture_step``: the line through a step's two samples departs from the next one by
        about the step again (its echo, no second step).
        """
        t2, f2, t1, f1, previous = self._steps
        departure = (unbiased - (f1 + (f1 - f2) * (stamp - t1) / (t1 - t2)) if t1 > t2
                     else math.nan)  # fewer than two samples known (NaN)
        self._steps = (t1, f1, stamp, unbiased, departure)
        if abs(previous) >= self._config.puncture_step:
            return math.nan
        return departure

    def _detect(
        self, stamp: float, force: float, position: float, velocity: float, armed: bool,
        step: float,
    ) -> str | None:
        """Rise-then-drop (003 sec. 4.3) or rise-then-step puncture detector.

        ``force`` is the smoothed F_int, ``step`` the unsmoothed force's :meth:`_step`.

        Returns:
            On the sample at which a puncture is detected, the rule that found it: ``'drop'``
            (also when the step rule fired too) or ``'step'``; else None.

        """
        config = self._config
        if not armed:
            if self._armed:
                self._disarm(keep_rise=self.entry_detected_position is None)
            return None
        if not self._armed:  # contact start, or advancing into uncut tissue again
            self._armed = True
            if not math.isfinite(self._trough):  # a rise kept over a pause goes on
                self._trough = force
                self._peak = force
                self._onset_position = position
        recent = self._recent
        while recent and recent[-1][1] <= force:
            recent.pop()
        recent.append((stamp, force, velocity, position))
        while recent[0][0] < stamp - config.puncture_window:
            recent.popleft()
        # the step rule needs the rise before the step (a step up would make its own rise)
        risen = self._peak - self._trough >= config.puncture_min_force
        if force < self._trough:
            self._trough = force  # a new trough: the rise is measured from here
            self._peak = force
        elif force > self._peak:
            self._peak = force
        if force - self._trough <= ONSET_FRACTION * config.puncture_min_force:
            self._onset_position = position  # the rise has not started yet
        stamp_at_max, recent_max, speed_at_max, position_at_max = recent[0]
        dropped = recent_max - force >= config.puncture_drop
        # the needle still advances: at that speed now, and it has covered that share of the
        # way since the maximum (a lagging velocity estimate still says so as the needle stops)
        advanced = position - position_at_max >= (
            config.puncture_speed_ratio * speed_at_max * (stamp - stamp_at_max))
        stepped = (config.puncture_step > 0.0 and self.entry_detected_position is None
                   and risen and abs(step) >= config.puncture_step)
        if (
            self._peak - self._trough >= config.puncture_min_force
            and (dropped or stepped)
            and velocity >= config.puncture_speed_ratio * speed_at_max and advanced
        ):
            self.puncture_positions.append(position_at_max if dropped else position)
            if self.entry_detected_position is None:
                self.entry_detected_position = self._onset_position
            self._trough = force  # the next puncture needs a new rise from after this one
            self._peak = force
            recent.clear()
            recent.append((stamp, force, velocity, position))
            return 'drop' if dropped else 'step'
        return None

    def update(
        self,
        stamp: float,
        force_z: float,
        position: float,
        velocity: float,
        acceleration: float,
        friction_force: float,
        *,
        estimate_age: float = 0.0,
        estimate_stale: bool = False,
        contact_length: float = math.nan,
    ) -> CuttingOutput | None:
        """Process one wrench sample.

        Args:
            stamp: Wrench stamp [s]; must increase from call to call.
            force_z: Measured axial force ``force.z`` [N] (bias not removed).
            position: Insertion position [m] at the stamp.
            velocity: Needle velocity v_f [m/s] at the stamp.
            acceleration: Needle acceleration a [m/s^2] at the stamp.
            friction_force: Friction force F_f [N] at the stamp.
            estimate_age: Age of the estimate [s], copied to the output.
            estimate_stale: Whether the estimate was stale, copied to the output; a stale sample
                never counts for the tare.
            contact_length: The shaft contact L [m] the friction estimate had (NaN: unknown).
                Where the step rule finds the surface's rupture on this sample and the friction
                had no contact (it was estimated before the entry was known), the tip force is
                at most the previous sample's: a rupture lets go of the tip load, so the rise
                is the shaft's friction (the friction output takes it).

        Returns:
            The output, or None if an input is not finite or the stamp does not increase (the
            state is then untouched, so the caller can count and log the drop).

        """
        values = (stamp, force_z, position, velocity, acceleration, friction_force)
        if not all(map(math.isfinite, values)) or stamp <= self._last_stamp:
            return None
        config = self._config
        self._last_stamp = stamp
        tip_depth = position - config.entry_position
        if self._tare_target > 0:
            self._collect_tare(force_z, tip_depth, velocity, estimate_stale)
        inertial_force = config.mass * acceleration  # math.md: m*a = force.z - F_int
        interaction_force = (force_z - self._bias) - inertial_force
        cutting_force = interaction_force - friction_force  # math.md: F_c = F_int - F_f

        advancing = velocity > config.stop_velocity
        uncut = tip_depth >= self._max_depth - config.track_tolerance
        armed = tip_depth >= 0.0 and advancing and (uncut or not self._surface_punctured)
        smoothed = self._smooth(interaction_force)
        step = self._step(stamp, force_z - inertial_force)
        rule = self._detect(stamp, smoothed, position, velocity, armed, step)
        detected = rule is not None
        if detected:
            self._puncture_count += 1
            self._surface_punctured = True
            if (rule == 'step' and contact_length <= MIN_CONTACT_LENGTH
                    and cutting_force > self._last_tip):
                cutting_force = self._last_tip  # the rupture's sample (update's contact_length)
                friction_force = interaction_force - cutting_force
        self._last_tip = cutting_force

        if tip_depth < 0.0:
            phase = Phase.OUTSIDE
        elif not self._surface_punctured:
            phase = Phase.DEFORMING
        elif velocity < -config.stop_velocity:
            phase = Phase.RETRACTING
        elif not advancing:
            phase = Phase.STOPPED
        elif uncut:
            phase = Phase.CUTTING
        else:
            phase = Phase.SLIDING
        self._max_depth = max(self._max_depth, tip_depth)
        return CuttingOutput(
            cutting_force=cutting_force,
            interaction_force=interaction_force,
            inertial_force=inertial_force,
            friction_force=friction_force,
            phase=phase,
            tip_depth=tip_depth,
            max_depth=self._max_depth,
            puncture_detected=detected,
            puncture_count=self._puncture_count,
            estimate_age=float(estimate_age),
            estimate_stale=bool(estimate_stale),
        )

    def update_many(self, stamps: FloatArray, force_z: FloatArray, estimates: EstimateColumns
                    ) -> tuple[FloatArray, npt.NDArray[np.int64]] | None:
        """:meth:`update_estimate` over many samples in the compiled kernel (same values).

        Returns:
            (floats, ints) per sample: the :mod:`.cutting_kernel` ``out_f`` / ``out_i``
            columns; or None when the moving average is longer than the kernel sums as numpy
            does (``MAX_SMOOTHING``): call :meth:`update_estimate` per sample then.

        """
        size = self._smoothing.shape[0]
        if size > _ck.MAX_SMOOTHING:
            return None
        cfg = self._config
        n = stamps.shape[0]
        values = estimates.values
        inputs = np.stack([stamps, force_z, values[:, _POSITION], values[:, _VELOCITY_FAST],
                           values[:, _ACCELERATION], values[:, _FRICTION], estimates.age,
                           values[:, _CONTACT_LENGTH]], axis=1)
        state = np.array([self._last_stamp, self._bias, self._bias_samples, self._tare_target,
                          self._tare_sum, self._tare_count, self._max_depth,
                          self._surface_punctured, self._puncture_count, self._smoothing_count,
                          self._smoothing_next, self._armed, self._trough, self._peak,
                          self._onset_position, math.nan if self.entry_detected_position is None
                          else self.entry_detected_position, 0.0, len(self._recent),
                          *self._steps, self._last_tip], dtype=np.float64)
        recent = np.empty((len(self._recent) + n + 1, 4))
        if self._recent:
            recent[:len(self._recent)] = list(self._recent)
        params = np.array([cfg.mass, cfg.entry_position, cfg.tare_max_velocity,
                           cfg.tare_max_force, cfg.stop_velocity, cfg.track_tolerance,
                           cfg.puncture_min_force, cfg.puncture_drop, cfg.puncture_window,
                           cfg.puncture_speed_ratio, ONSET_FRACTION, cfg.puncture_step])
        out_f = np.empty((n, 7))
        out_i = np.empty((n, 5), dtype=np.int64)
        punctures = np.empty(n)
        found = _ck.KERNEL(np.ascontiguousarray(inputs), np.ascontiguousarray(estimates.stale),
                           params, state, self._smoothing, recent, out_f, out_i, punctures)
        (self._last_stamp, self._bias, self._tare_sum, self._max_depth, self._trough,
         self._peak, self._onset_position) = (float(state[k]) for k in (
             _ck._S_LAST_STAMP, _ck._S_BIAS, _ck._S_TARE_SUM, _ck._S_MAX_DEPTH,
             _ck._S_TROUGH, _ck._S_PEAK, _ck._S_ONSET))
        (self._bias_samples, self._tare_target, self._tare_count, self._puncture_count,
         self._smoothing_count, self._smoothing_next) = (int(state[k]) for k in (
             _ck._S_BIAS_SAMPLES, _ck._S_TARE_TARGET, _ck._S_TARE_COUNT, _ck._S_COUNT,
             _ck._S_SMOOTH_COUNT, _ck._S_SMOOTH_NEXT))
        t2, f2, t1, f1, last = (float(state[k]) for k in (
            _ck._S_STEP_T2, _ck._S_STEP_F2, _ck._S_STEP_T1, _ck._S_STEP_F1, _ck._S_STEP_LAST))
        self._steps = (t2, f2, t1, f1, last)
        self._last_tip = float(state[_ck._S_LAST_TIP])
        self._surface_punctured = bool(state[_ck._S_PUNCTURED])
        self._armed = bool(state[_ck._S_ARMED])
        if self.entry_detected_position is None and not math.isnan(state[_ck._S_ENTRY]):
            self.entry_detected_position = float(state[_ck._S_ENTRY])
        head, length = int(state[_ck._S_RECENT_HEAD]), int(state[_ck._S_RECENT_LENGTH])
        rows = recent[(head + np.arange(length)) % recent.shape[0]].tolist()
        self._recent = deque(tuple(row) for row in rows)
        self.puncture_positions.extend(punctures[:found].tolist())
        return out_f, out_i

    def update_estimate(
        self, stamp: float, force_z: float, estimate: Estimate
    ) -> CuttingOutput | None:
        """Process one wrench sample with an estimate from :meth:`EstimateBuffer.interpolate`.

        Args:
            stamp: Wrench stamp [s].
            force_z: Measured axial force [N].
            estimate: The estimate at ``stamp``; its fast velocity drives the phase logic.

        Returns:
            As :meth:`update` (None also for a MISSING estimate, whose values are NaN).

        Raises:
            CuttingError: If the estimate's status is WAIT (hold the sample and retry).

        """
        if estimate.status is EstimateStatus.WAIT:
            raise CuttingError(f'estimate at stamp {stamp} is WAIT: hold the sample and retry')
        return self.update(
            stamp,
            force_z,
            estimate.position,
            estimate.velocity_fast,
            estimate.acceleration,
            estimate.friction_force,
            estimate_age=estimate.age,
            estimate_stale=estimate.stale,
            contact_length=estimate.contact_length,
        )


class CuttingSeries(NamedTuple):
    """Batch result of :func:`run`: one entry per wrench sample.

    Rows the estimator refused (``valid`` False) hold NaN floats, phase 0 and False flags.

    Attributes:
        cutting_force: F_c [N].
        interaction_force: F_int [N].
        inertial_force: m*a [N].
        friction_force: F_f [N].
        phase: Phase values (uint8).
        tip_depth: [m].
        max_depth: [m].
        puncture_detected: bool.
        puncture_count: uint32.
        estimate_age: [s].
        estimate_stale: bool.
        status: :class:`EstimateStatus` of the interpolated estimate (uint8).
        valid: False where the sample was refused (NaN input, missing estimate).

    """

    cutting_force: FloatArray
    interaction_force: FloatArray
    inertial_force: FloatArray
    friction_force: FloatArray
    phase: npt.NDArray[np.uint8]
    tip_depth: FloatArray
    max_depth: FloatArray
    puncture_detected: npt.NDArray[np.bool_]
    puncture_count: npt.NDArray[np.uint32]
    estimate_age: FloatArray
    estimate_stale: npt.NDArray[np.bool_]
    status: npt.NDArray[np.uint8]
    valid: npt.NDArray[np.bool_]


def run(
    config: CuttingConfig,
    wrench_stamp: npt.ArrayLike,
    force_z: npt.ArrayLike,
    estimate_stamp: npt.ArrayLike,
    position: npt.ArrayLike,
    velocity_fast: npt.ArrayLike,
    velocity_slow: npt.ArrayLike,
    acceleration: npt.ArrayLike,
    friction_force: npt.ArrayLike,
    *,
    contact_length: npt.ArrayLike | None = None,
    estimator: CuttingEstimator | None = None,
) -> CuttingSeries:
    """Run the cutting estimator over whole recordings (offline), with the live code path.

    Estimates are pushed into an :class:`EstimateBuffer` in stamp order; before each wrench
    sample at ``t`` every estimate stamped up to ``t + max_wait`` is pushed (those a live node
    would have waited for, with zero transport latency), then :meth:`EstimateBuffer.interpolate`
    (never WAIT offline) and :meth:`CuttingEstimator.update_estimate` are called.

    Args:
        config: Parameters.
        wrench_stamp: Wrench stamps [s], increasing, shape (N,).
        force_z: ``force.z`` [N], shape (N,).
        estimate_stamp: Estimate stamps [s], shape (M,).
        position: Insertion position [m], shape (M,).
        velocity_fast: v_f [m/s], shape (M,).
        velocity_slow: v_s [m/s], shape (M,).
        acceleration: a [m/s^2], shape (M,).
        friction_force: F_f [N], shape (M,).
        contact_length: L [m], shape (M,); zeros when None.
        estimator: Estimator to run (its state carries over and is left at the end state, e.g.
            for ``entry_detected_position``); a new one from ``config`` when None.

    Returns:
        The outputs, one row per wrench sample.

    Raises:
        ValueError: If array shapes disagree.

    """
    t_wrench = np.asarray(wrench_stamp, dtype=np.float64)
    f_wrench = np.asarray(force_z, dtype=np.float64)
    t_est = np.asarray(estimate_stamp, dtype=np.float64)
    columns = [
        np.asarray(column, dtype=np.float64)
        for column in (position, velocity_fast, velocity_slow, acceleration, friction_force)
    ]
    columns.append(
        np.zeros_like(t_est)
        if contact_length is None
        else np.asarray(contact_length, dtype=np.float64)
    )
    if t_wrench.shape != f_wrench.shape or t_wrench.ndim != 1:
        raise ValueError(f'wrench_stamp {t_wrench.shape} and force_z {f_wrench.shape} differ')
    for column in columns:
        if column.shape != t_est.shape or t_est.ndim != 1:
            raise ValueError(f'estimate arrays must all have shape {t_est.shape}')
    order = np.argsort(t_est, kind='stable')
    core = estimator if estimator is not None else CuttingEstimator(config)
    buffer = EstimateBuffer.from_config(config)
    n = t_wrench.shape[0]
    out = CuttingSeries(
        cutting_force=np.full(n, np.nan),
        interaction_force=np.full(n, np.nan),
        inertial_force=np.full(n, np.nan),
        friction_force=np.full(n, np.nan),
        phase=np.zeros(n, dtype=np.uint8),
        tip_depth=np.full(n, np.nan),
        max_depth=np.full(n, np.nan),
        puncture_detected=np.zeros(n, dtype=np.bool_),
        puncture_count=np.zeros(n, dtype=np.uint32),
        estimate_age=np.full(n, np.nan),
        estimate_stale=np.zeros(n, dtype=np.bool_),
        status=np.zeros(n, dtype=np.uint8),
        valid=np.zeros(n, dtype=np.bool_),
    )
    at_wrench = _interpolated(buffer, config.max_wait, t_wrench, t_est[order],
                              np.stack([column[order] for column in columns], axis=1)
                              if order.size else np.empty((0, _N_VALUES)))
    if at_wrench is None:
        at_wrench = EstimateColumns.of(_pushed(buffer, config.max_wait, t_wrench.tolist(),
                                               t_est[order], [c[order] for c in columns]))
    out.status[:] = at_wrench.status
    batch = core.update_many(t_wrench, f_wrench, at_wrench)
    if batch is not None:
        floats, ints = batch
        ok = ints[:, _ck._I_VALID] == 1
        out.valid[ok] = True
        for name, k in (('cutting_force', _ck._F_CUT), ('interaction_force', _ck._F_INTERACTION),
                        ('inertial_force', _ck._F_INERTIAL), ('friction_force', _ck._F_FRICTION),
                        ('tip_depth', _ck._F_DEPTH), ('max_depth', _ck._F_MAX_DEPTH),
                        ('estimate_age', _ck._F_AGE)):
            getattr(out, name)[ok] = floats[ok, k]
        for name, k in (('phase', _ck._I_PHASE), ('puncture_detected', _ck._I_DETECTED),
                        ('puncture_count', _ck._I_COUNT), ('estimate_stale', _ck._I_STALE)):
            getattr(out, name)[ok] = ints[ok, k]
        return out
    wrench_stamps = t_wrench.tolist()
    forces = f_wrench.tolist()
    update = core.update_estimate
    produced: list[int] = []
    results: list[CuttingOutput] = []
    for i, estimate in enumerate(at_wrench.estimates()):
        result = update(wrench_stamps[i], forces[i], estimate)
        if result is not None:
            produced.append(i)
            results.append(result)
    if produced:  # one assignment per column (the values cast as element-wise assignment does)
        out.valid[produced] = True
        for name, values in zip(CuttingOutput._fields, zip(*results, strict=True), strict=True):
            getattr(out, name)[produced] = values
    return out
