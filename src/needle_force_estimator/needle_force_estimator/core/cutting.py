"""The cutting estimator per wrench sample: :class:`CuttingEstimator` (no rclpy).

For every wrench sample (docs/models.md, Cutting force)::

    F_int = (force.z - bias) - m*a        # interaction force: Newton on the needle assembly
    F_c   = F_int - F_f                   # cutting force: interaction minus shaft friction

with ``a`` and ``F_f`` the velocity/friction estimates at the wrench stamp
(:class:`~.estimate_buffer.EstimateBuffer`). ``F_c`` is reported in every phase (it is the
estimate), but it only means a cutting force while the tip advances into uncut tissue
(``PHASE_CUTTING``). The estimator does the F/T bias tare, ``F_int``, ``F_c``, the phase
classification, puncture detection (003 sec. 4.3's drop rule and the suite's step rule, both
described with their evidence in docs/models.md, Puncture detection) and the deepest point
reached. Its configuration is :mod:`.cutting_config`; :mod:`.cutting_batch` runs the same object
over whole arrays.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from . import cutting_kernel as _ck
from .cutting_config import ONSET_FRACTION, CuttingConfig, CuttingError, CuttingOutput, Phase
from .estimate_buffer import (
    ACCELERATION,
    CONTACT_LENGTH,
    FRICTION,
    POSITION,
    VELOCITY_FAST,
    Estimate,
    EstimateColumns,
    EstimateStatus,
)
from .friction_kernels import MIN_CONTACT_LENGTH

__all__ = ['NO_BIAS', 'CuttingEstimator', 'tare_line']

#: A bias at most this [N] is no bias: the tare never ran (a tared one holds the noise's mean).
NO_BIAS = 1e-12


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
        tare_at_contact: Samples in the F/T bias when the tip first reached the tissue surface
            (``tip_depth >= 0``): ``tare_samples`` when the tare completed before contact,
            fewer when it completed at contact with what it had, 0 when it never ran (the
            sensor's offset is then in every force); None before the first contact.

    """

    entry_detected_position: float | None
    puncture_positions: list[float]
    tare_at_contact: int | None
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
        self.tare_at_contact = None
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
        """F/T bias [N] subtracted from ``force.z``.

        While the first tare collects, the mean of its samples so far (so a sensor offset is
        off the forces from the first sample at rest); 0 before any sample counted.
        """
        return self._bias_in_use()

    def _bias_in_use(self) -> float:
        if self._bias_samples == 0 and self._tare_count > 0:  # the first tare, collecting
            return self._tare_sum / self._tare_count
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
        new one is complete (before a first bias, the mean of the samples so far). If the tip
        enters the tissue before enough samples were taken, the mean of those taken is used; a
        tare requested with the tip inside waits until it is out.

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
        if self.tare_at_contact is None and tip_depth >= 0.0:
            self.tare_at_contact = self._bias_samples
        inertial_force = config.mass * acceleration  # math.md: m*a = force.z - F_int
        interaction_force = (force_z - self._bias_in_use()) - inertial_force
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
        values = estimates.values
        inputs = np.ascontiguousarray(np.stack([
            stamps, force_z, values[:, POSITION], values[:, VELOCITY_FAST],
            values[:, ACCELERATION], values[:, FRICTION], estimates.age,
            values[:, CONTACT_LENGTH]], axis=1))
        stale = np.ascontiguousarray(estimates.stale)
        start = 0
        parts: list[tuple[FloatArray, npt.NDArray[np.int64]]] = []
        if self.tare_at_contact is None:  # the kernel runs to the first contact, then on
            with np.errstate(invalid='ignore'):
                inside = np.flatnonzero(np.isfinite(inputs[:, :6]).all(axis=1) & (
                    inputs[:, 2] - self._config.entry_position >= 0.0))
            for row in inside.tolist():
                if row < start:
                    continue
                parts.append(self._kernel(inputs[start:row + 1], stale[start:row + 1]))
                start = row + 1
                if parts[-1][1][-1, _ck._I_VALID] == 1:  # the kernel took it: the contact
                    self.tare_at_contact = self._bias_samples
                    break
        parts.append(self._kernel(inputs[start:], stale[start:]))
        if len(parts) == 1:
            return parts[0]
        return (np.concatenate([f for f, _ in parts]), np.concatenate([i for _, i in parts]))

    def _kernel(self, inputs: FloatArray, stale: npt.NDArray[np.bool_]
                ) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        """The compiled kernel over ``inputs`` rows (:meth:`update_many`'s columns)."""
        cfg = self._config
        n = inputs.shape[0]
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
        found = _ck.KERNEL(np.ascontiguousarray(inputs), np.ascontiguousarray(stale), params,
                           state, self._smoothing, recent, out_f, out_i, punctures)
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


def tare_line(bias_samples: int | None, bias: float, tare_samples: int, entry_position: float
              ) -> tuple[str, bool]:
    """The F/T tare at the first contact in words, and whether it never completed.

    Args:
        bias_samples: Samples in the bias at the first contact (None: not known, offline:
            the bias alone tells); None with ``bias`` NaN: the tip never reached the surface.
        bias: The bias [N] at the first contact.
        tare_samples: The configured ``tare_samples``.
        entry_position: The configured tissue surface [m].

    """
    if math.isnan(bias):
        return '', False
    if tare_samples == 0:
        return f'F/T tare off (tare_samples 0): bias {bias:.4f} N at contact', False
    never = bias_samples == 0 if bias_samples is not None else abs(bias) <= NO_BIAS
    if never:
        return (f'the F/T tare never completed before contact: the tip reached the tissue '
                f'surface (entry_position={entry_position:g} m) before {tare_samples} samples '
                'at rest outside it, so the sensor\'s offset is in every force; give the '
                'surface (entry_position, once for every stage) and start with the needle '
                'outside it at rest, or call ~/tare with the needle free'), True
    count = '' if bias_samples is None or bias_samples >= tare_samples else (
        f' ({bias_samples} of {tare_samples} samples: the tip reached the surface first)')
    return f'F/T tare done before contact: bias {bias:.4f} N{count}', False
