"""LuGre-family needle-tissue friction models (002; math.md "LuGre family") and the contact.

:class:`ContactTracker` gives the shaft's contact length L from the insertion (the ``contact_mode``
parameter).

Models (``model`` parameter):

- ``'I'``: static quasi-steady LuGre, uniform load over the contact length L (002 eq. 9), F_n = 1.
- ``'II'``: point (lumped) LuGre, F_n = 1 (002 eq. 13).
- ``'III-A'`` / ``'III-B'``: distributed LuGre with a right / isosceles trapezoidal normal-load
  intensity of ramp width w (002 eq. 16-19): the mean state gets the term ``beta(L) v z`` and the
  load is ``F_n(L)``, scaled so that ``F_n(reference_length) = 1`` as in the identification.
- ``'karnopp'``: ``F = C sign(v) + B v`` (the paper's static benchmark).

The dynamic models use the exact update of the linear z equation over a step with v held
(math.md): with ``c = sigma0 |v| / g(v) - beta v``::

    z <- z exp(-c dt) + v dt (1 - exp(-c dt)) / (c dt)        (= z + v dt for c = 0)

written with ``expm1`` so that it is accurate for every c, including c -> 0 and c < 0. The
force uses the derivative at the end of the step, ``dz/dt = v - c z``.

Edge cases (all outputs stay finite for every finite input):

- Contact: when ``contact_length <= MIN_CONTACT_LENGTH`` (needle outside the tissue, negative
  lengths included) there is no contact: force, normal load and bristle state are 0 and the state
  is cleared (the bristles relax when the shaft leaves the tissue). beta ~ 1/L is never evaluated
  there.
- ``c < 0`` (III-B retracting, III-A inserting, at contact lengths below ~(lambda+1) g/sigma0,
  a few mm): the averaged lumped equation has no stable equilibrium and z would grow
  exponentially. The state is clamped to ``|z| <= mu_s / sigma0``: the LuGre invariant set,
  which bounds every bristle of the distributed model and hence also their load-weighted mean
  (002 eq. 10). While clamped and pushed outward, ``dz/dt = 0``. The growth exponent over one
  step is capped (``MAX_GROWTH_EXPONENT``) so a huge dt cannot overflow before the clamp.
- ``v = 0``: c = 0, the state is held, ``F = F_n sigma0 z``.
- Time: the first sample after construction/``reset()`` has dt = 0; a stamp going backwards
  clears the state and restarts with dt = 0 (reported as ``reset``). Non-finite stamp, velocity or
  contact length: :meth:`FrictionModel.update` returns ``None`` and leaves the state untouched.

The suite's estimator goes beyond the papers and is the default; the papers' estimator is
``bristle_drive='velocity'`` with ``velocity_source='slow'`` (:data:`PAPER_OPTIONS`, the
``paper_*.yaml`` presets):

- ``bristle_drive='displacement'`` (default): the bristle state follows the encoder displacement
  through a play operator one encoder count wide (``displacement_deadband``; < 0: the count
  learnt, :class:`EncoderCount`), no lag at reversals and stops; the velocity only enters g(v),
  sigma1 dz/dt and sigma2 v (``damping_rate``: dz/dt from the velocity or the state's step).
- ``tissue_stiffness`` / ``tissue_damping``: a massless Kelvin-Voigt tissue dragged by the
  friction, ``k_t x_t + c_t dx_t/dt = F_f``, its velocity solved each step (Newton);
  ``tissue_engagement='contact'`` scales k_t, c_t with L / thickness and carries the surface.
- ``velocity_filter`` > 0: the velocity terms take the encoder's own velocity through a
  first-order low-pass of that time constant instead of the velocity given.

One implementation of each equation (plain module-level scalar ``math`` code in
:mod:`.friction_kernels`) serves the per-sample :meth:`FrictionModel.update` (run as Python) and
the batch :func:`run` (the same source compiled once per machine with numba, cached on disk, when
numba is importable).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import BoolArray, FloatArray
from needle_common.params import ConfigError, check_range

from ..compiled.jit import COMPILED
from .friction_config import (
    DEADBAND_SLOT,
    MIN_ENCODER_STEP,
    FrictionConfig,
    FrictionOutput,
    FrictionRun,
)
from .friction_kernels import KERNEL as _COMPILED_KERNEL
from .friction_kernels import KERNEL_DISPLACEMENT as _COMPILED_DISPLACEMENT
from .friction_kernels import (
    MAX_GROWTH_EXPONENT,
    MIN_CONTACT_LENGTH,
    MODEL_I_SPLIT,
    REJECTED,
    RESET,
    SAMPLE,
    SAMPLE_DISPLACEMENT,
    beta_iii_a,
    beta_iii_b,
    bristle_step,
    load_sample_displacement,
    normal_load_iii_a,
    normal_load_iii_b,
    sign_of,
    stribeck,
)

__all__ = [
    'COMPILED', 'ConfigError', 'ContactTracker', 'EncoderCount', 'FrictionModel',
    'MAX_GROWTH_EXPONENT', 'MIN_CONTACT_LENGTH', 'beta_iii_a', 'beta_iii_b', 'count_runs',
    'fit_karnopp', 'model_i_force', 'model_ii_steady_state', 'normal_load_iii_a',
    'normal_load_iii_b', 'run', 'stribeck',
]


class ContactTracker:
    """Shaft length in contact with the tissue, from the insertion position.

    - ``'fixed'``: always ``contact_length`` (the identification set-up: the needle passes
      through a phantom of known thickness).
    - ``'tracked'``: ``L = clip(position - entry_position, 0, tissue_thickness)``, the cap only
      when ``tissue_thickness > 0`` (the tip has left through the far face; L stays at the
      thickness until it re-enters on retraction).
    - ``'detected'``: as ``'tracked'`` with the entry position set at run time by
      :meth:`set_entry` (e.g. when the cutting estimator detects the puncture); 0 until then.

    Args:
        config: Friction parameters (the contact fields are used).

    """

    def __init__(self, config: FrictionConfig | None = None) -> None:
        """Create a tracker; in ``'detected'`` mode no entry is known yet."""
        self._config = config if config is not None else FrictionConfig()
        self._mode = self._config.contact_mode
        self._thickness = self._config.tissue_thickness
        self._entry: float | None = (
            None if self._mode == 'detected' else self._config.entry_position
        )

    @property
    def entry_position(self) -> float | None:
        """Insertion position [m] of the tissue surface, ``None`` while undetected."""
        return self._entry

    def set_entry(self, position: float) -> None:
        """Set the insertion position [m] at which the tip entered the tissue.

        Raises:
            ConfigError: If the position is not finite.

        """
        self._entry = check_range('entry_position', position)

    def clear_entry(self) -> None:
        """Forget a detected entry (``'detected'`` mode: contact is 0 again until set)."""
        if self._mode == 'detected':
            self._entry = None

    def contact_length(self, position: float) -> float:
        """Return the contact length L [m] at an insertion position [m] (NaN if not finite)."""
        if self._mode == 'fixed':
            return self._config.contact_length
        if not math.isfinite(position):
            return math.nan
        if self._entry is None:
            return 0.0
        length = position - self._entry
        if length < 0.0:
            return 0.0
        if self._thickness > 0.0 and length > self._thickness:
            return self._thickness
        return length

    def contact_lengths(self, positions: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`contact_length` (with the current entry) over positions [m]."""
        position_array = np.asarray(positions, dtype=np.float64)
        if self._mode == 'fixed':
            return np.full(position_array.shape, self._config.contact_length)
        if self._entry is None:
            return np.where(np.isfinite(position_array), 0.0, np.nan)
        upper = self._thickness if self._thickness > 0.0 else np.inf
        return np.clip(position_array - self._entry, 0.0, upper)


class _Python(NamedTuple):
    """The composed model functions as plain Python (the per-sample path; tests call them)."""

    model_i: Callable[..., tuple[float, float]]
    bristle_step: Callable[..., tuple[float, float]]
    sample: Callable[..., tuple[int, float, float, float, float, float, float, float]]


_PY = _Python(MODEL_I_SPLIT, bristle_step, SAMPLE)


# --------------------------------------------------------------------------- public helpers


def model_i_force(
    v: float,
    contact_length: float,
    sigma0: float,
    sigma2: float,
    mu_s: float,
    mu_c: float,
    alpha: float,
    *,
    normal_load: float = 1.0,
) -> float:
    """Model I (static quasi-steady LuGre, uniform load), 002 eq. 9.

    ``F = F_n (sign(v) g [1 - g/(sigma0 L) (1 - exp(-sigma0 L/g))] + sigma2 v)``

    Args:
        v: Relative velocity [m/s].
        contact_length: L [m] (> 0; the limit L -> 0 gives ``F_n sigma2 v``).
        sigma0: Bristle stiffness [N/m].
        sigma2: Viscous coefficient [N s/m].
        mu_s: Static friction [N].
        mu_c: Coulomb friction [N].
        alpha: Stribeck decay [s/m].
        normal_load: F_n [-].

    Returns:
        Friction force [N].

    """
    _, force = MODEL_I_SPLIT(v, contact_length, sigma0, mu_s, mu_c, alpha)
    return normal_load * (force + sigma2 * v)


def model_ii_steady_state(
    v: float,
    sigma2: float,
    mu_s: float,
    mu_c: float,
    alpha: float,
    *,
    normal_load: float = 1.0,
) -> float:
    """Steady-state force of Model II at constant v: ``F_n (sign(v) g(v) + sigma2 v)``.

    Args:
        v: Relative velocity [m/s].
        sigma2: Viscous coefficient [N s/m].
        mu_s: Static friction [N].
        mu_c: Coulomb friction [N].
        alpha: Stribeck decay [s/m].
        normal_load: F_n [-].

    Returns:
        Friction force [N].

    """
    return normal_load * (sign_of(v) * stribeck(v, mu_s, mu_c, alpha) + sigma2 * v)


def fit_karnopp(v: npt.ArrayLike, force: npt.ArrayLike) -> tuple[float, float]:
    """Least-squares fit of the Karnopp benchmark ``F = C sign(v) + B v`` (002).

    Non-finite samples are ignored.

    Args:
        v: Relative velocities [m/s].
        force: Friction forces [N].

    Returns:
        ``(C [N], B [N s/m])``.

    Raises:
        ConfigError: If the inputs differ in shape or leave fewer than two usable samples.

    """
    velocity = np.asarray(v, dtype=np.float64).ravel()
    measured = np.asarray(force, dtype=np.float64).ravel()
    if velocity.shape != measured.shape:
        raise ConfigError(
            f'fit_karnopp: v and force must have one length, got {velocity.size} and '
            f'{measured.size}'
        )
    keep = np.isfinite(velocity) & np.isfinite(measured)
    velocity = velocity[keep]
    measured = measured[keep]
    design = np.column_stack([np.sign(velocity), velocity])
    if velocity.size < 2 or np.linalg.matrix_rank(design) < 2:
        raise ConfigError(
            f'fit_karnopp: {velocity.size} usable samples; need at least two with distinct, '
            'non-zero velocities'
        )
    solution, *_ = np.linalg.lstsq(design, measured, rcond=None)
    return float(solution[0]), float(solution[1])


class EncoderCount:
    """One encoder count learnt from the positions: the smallest nonzero step seen so far.

    The displacement deadband's default (``displacement_deadband < 0``): a quantised encoder's
    positions move by whole counts, and the smallest step a recording shows (at a reversal, a
    stop or a servo dither) is one count. Until a step is seen the count is 0 (the raw encoder).
    Non-finite positions are skipped. The batch form :meth:`learn_batch` gives, per sample, the
    count the per-sample form :meth:`learn` would have returned there.
    """

    def __init__(self) -> None:
        """Start with no step seen."""
        self.count = 0.0
        self._last = math.nan

    def learn(self, position: float) -> float:
        """Take one position [m]; return the count [m] learnt up to and including it."""
        if math.isfinite(position):
            step = abs(position - self._last)  # NaN before the first finite position
            if step > MIN_ENCODER_STEP and (self.count == 0.0 or step < self.count):
                self.count = step
            self._last = position
        return self.count

    def learn_batch(self, positions: FloatArray) -> FloatArray:
        """:meth:`learn` over an array: the count [m] after each sample (state carried on)."""
        finite = np.isfinite(positions)
        if not np.any(finite):
            return np.full(positions.shape, self.count)
        index = np.where(finite, np.arange(positions.size), -1)
        np.maximum.accumulate(index, out=index)  # last finite sample at or before each
        previous = np.concatenate(([self._last], positions[np.maximum(index, 0)][:-1]))
        previous[1:][index[:-1] < 0] = self._last  # no finite sample before: the carried one
        steps = np.abs(positions - previous)
        steps = np.where(finite & (steps > MIN_ENCODER_STEP), steps, np.inf)
        start = self.count if self.count > 0.0 else np.inf
        counts = np.minimum.accumulate(np.concatenate(([start], steps)))[1:]
        self.count = float(counts[-1]) if np.isfinite(counts[-1]) else 0.0
        self._last = float(positions[index[-1]]) if index[-1] >= 0 else self._last
        return np.where(np.isfinite(counts), counts, 0.0)


class FrictionModel:
    """A friction model fed sample by sample (:meth:`update`) or in batches (:meth:`process`).

    Args:
        config: Model parameters.

    """

    def __init__(self, config: FrictionConfig | None = None) -> None:
        """Create a model at rest (z = 0) waiting for its first sample."""
        self._config = config if config is not None else FrictionConfig()
        cfg = self._config
        self._args = (
            cfg.model_code, cfg.sigma0, cfg.sigma1, cfg.sigma2, cfg.mu_s, cfg.mu_c, cfg.alpha,
            cfg.shape_exponent, cfg.ramp_width, cfg.intensity, cfg.karnopp_coulomb,
            cfg.karnopp_viscous,
        )
        self._spin_args = (cfg.needle_radius, cfg.velocity_filter)
        self._sample = SAMPLE
        self._displacement = cfg.drive == 'displacement'
        if self._displacement:
            load_sample_displacement()  # at construction (node start), not at the first sample
        engaged = cfg.tissue_thickness if cfg.tissue_engagement == 'contact' else 0.0
        self._tissue_args = (cfg.tissue_stiffness, cfg.tissue_damping, cfg.displacement_deadband,
                             cfg.damping_rate == 'step', engaged, cfg.velocity_filter)
        #: the learnt encoder count (``displacement_deadband < 0``), kept through reset()
        self._count = EncoderCount() if cfg.displacement_deadband < 0.0 else None
        self.reset()

    @property
    def config(self) -> FrictionConfig:
        """The model's parameters."""
        return self._config

    @property
    def bristle_state(self) -> float:
        """Current mean bristle deflection z [m]."""
        return self._z

    @property
    def displacement_deadband(self) -> float:
        """The deadband [m] in use: the given one, or the encoder count learnt so far."""
        if self._count is not None:
            return self._count.count
        return self._config.displacement_deadband

    @property
    def tissue_displacement(self) -> float:
        """Current tissue displacement x_t [m] (0 without a tissue state)."""
        return self._x_t

    def reset(self) -> None:
        """Clear the state; the next sample starts with z = 0 and dt = 0."""
        self._z = self._last_stamp = self._last_position = self._x_t = self._u = 0.0
        self._w = self._zt = self._wt = 0.0
        self._initialized = False
        self._last_rotation = math.nan  # the spin's state: (zt, the rotation, omega r)

    def update(
        self, stamp: float, relative_velocity: float, contact_length: float,
        position: float = math.nan, rotation: float = math.nan,
    ) -> FrictionOutput | None:
        """Advance the model to ``stamp`` with the velocity held since the previous sample.

        Args:
            stamp: Sample time [s].
            relative_velocity: Needle-tissue relative velocity v [m/s] (the needle velocity
                with ``bristle_drive='displacement'``: the tissue state removes the tissue's).
            contact_length: Shaft length in contact L [m] (see :class:`ContactTracker`).
            position: Encoder insertion position [m]; drives the bristle state with
                ``bristle_drive='displacement'`` (unused otherwise).
            rotation: ``needle_rotation`` [rad]; NaN (none) or needle_radius 0: the 1-D model.

        Returns:
            The estimate, or ``None`` if an input is NaN/inf (state untouched).

        """
        if self._displacement:
            return self._update_displacement(stamp, relative_velocity, contact_length, position,
                                             rotation)
        status, z, force, load, zt, force_t, last_rotation, wt = self._sample(
            self._z, self._last_stamp, self._initialized, stamp, relative_velocity,
            contact_length, *self._args, self._zt, self._last_rotation, self._wt, rotation,
            *self._spin_args,
        )
        if status == REJECTED:
            return None
        self._z = z
        self._last_stamp = stamp
        self._initialized = True
        self._zt, self._last_rotation, self._wt = zt, last_rotation, wt
        return FrictionOutput(
            force, z, load, contact_length if contact_length > 0.0 else 0.0, relative_velocity,
            self._config.force_std(force), self._config.needle_radius * force_t, wt
        )

    def _update_displacement(self, stamp: float, velocity: float, contact_length: float,
                             position: float, rotation: float) -> FrictionOutput | None:
        tissue = self._tissue_args
        if self._count is not None:
            k_t, c_t, _, rate_by_step, engaged, tau = tissue
            tissue = (k_t, c_t, self._count.learn(position), rate_by_step, engaged, tau)
        status, z, force, load, x_t, u, y, w, zt, force_t, last_rotation, wt = SAMPLE_DISPLACEMENT(
            self._z, self._last_stamp, self._initialized, self._last_position, self._x_t, self._u,
            self._w, stamp, velocity, position, contact_length, *self._args, *tissue, self._zt,
            self._last_rotation, self._wt, rotation, self._config.needle_radius)
        if status == REJECTED:
            return None
        self._z = z
        self._last_stamp = stamp
        self._last_position = y
        self._x_t = x_t
        self._u = u
        self._w = w
        self._zt, self._last_rotation, self._wt = zt, last_rotation, wt
        self._initialized = True
        used = w if self._config.velocity_filter > 0.0 else velocity
        return FrictionOutput(
            force, z, load, contact_length if contact_length > 0.0 else 0.0, used - u,
            self._config.force_std(force), self._config.needle_radius * force_t, wt
        )

    def process(
        self,
        stamps: npt.ArrayLike,
        relative_velocity: npt.ArrayLike,
        contact_length: npt.ArrayLike,
        position: npt.ArrayLike | None = None,
        rotation: npt.ArrayLike | None = None,
    ) -> FrictionRun:
        """Process a batch, continuing from (and updating) the current state.

        Args:
            stamps: Sample times [s], shape (n,).
            relative_velocity: v [m/s], shape (n,).
            contact_length: L [m], shape (n,) or a scalar (broadcast).
            position: Encoder insertion position [m], shape (n,) (``bristle_drive=
                'displacement'``: required; ignored otherwise).
            rotation: ``needle_rotation`` [rad], shape (n,); None or NaN: none (no spin).

        Returns:
            Arrays identical to calling :meth:`update` per sample.

        Raises:
            ConfigError: If the shapes do not match, or the position is missing where needed.

        """
        stamp_array = np.ascontiguousarray(stamps, dtype=np.float64)
        velocity_array = np.ascontiguousarray(relative_velocity, dtype=np.float64)
        length_array = np.ascontiguousarray(
            np.broadcast_to(np.asarray(contact_length, dtype=np.float64), stamp_array.shape)
            if np.ndim(contact_length) == 0
            else contact_length,
            dtype=np.float64,
        )
        if (
            stamp_array.ndim != 1
            or velocity_array.shape != stamp_array.shape
            or length_array.shape != stamp_array.shape
        ):
            raise ConfigError(
                'stamps, relative_velocity and contact_length must be 1-D arrays of one length, '
                f'got shapes {stamp_array.shape}, {velocity_array.shape}, {length_array.shape}'
            )
        rotation_array = np.ascontiguousarray(np.nan if rotation is None else rotation,
                                              dtype=np.float64)
        if rotation_array.shape != stamp_array.shape:  # None: NaN throughout
            rotation_array = np.broadcast_to(rotation_array, stamp_array.shape).copy()
        if self._displacement:
            if position is None:
                raise ConfigError("bristle_drive='displacement' needs the encoder position")
            return self._process_displacement(stamp_array, velocity_array, length_array,
                                              np.ascontiguousarray(position, dtype=np.float64),
                                              rotation_array)
        state = np.array(
            [self._z, self._last_stamp, 1.0 if self._initialized else 0.0, self._zt,
             self._last_rotation, self._wt], dtype=np.float64
        )
        params = np.array((*self._args, *self._spin_args), dtype=np.float64)
        n = stamp_array.shape[0]
        out = np.empty((n, 5), dtype=np.float64)
        flags = np.empty(n, dtype=np.int8)
        _COMPILED_KERNEL(stamp_array, velocity_array, length_array, rotation_array, state,
                         params, out, flags)
        self._z = float(state[0])
        self._last_stamp = float(state[1])
        self._initialized = bool(state[2] != 0.0)
        self._zt, self._last_rotation, self._wt = (float(x) for x in state[3:6])
        return self._run(out, flags, length_array,
                         np.where(flags != REJECTED, velocity_array, np.nan))

    def _run(self, out: FloatArray, flags: npt.NDArray[np.int8], lengths: FloatArray,
             relative_velocity: FloatArray) -> FrictionRun:
        """A kernel's outputs (force, z, load first; the tangential force, the slip last)."""
        valid = flags != REJECTED
        return FrictionRun(out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy(),
                           np.where(valid, np.maximum(lengths, 0.0), np.nan), relative_velocity,
                           flags == RESET, valid, self._force_std(out[:, 0], valid),
                           self._config.needle_radius * out[:, -2], out[:, -1].copy())

    def _force_std(self, force: FloatArray, valid: BoolArray) -> FloatArray:
        """:meth:`FrictionConfig.force_std` per sample (NaN where refused)."""
        return np.where(valid, np.where(force != 0.0, self._config.model_error_floor, 0.0),
                        np.nan)

    def _process_displacement(self, stamps: FloatArray, velocity: FloatArray,
                              lengths: FloatArray, positions: FloatArray,
                              rotations: FloatArray) -> FrictionRun:
        if positions.shape != stamps.shape:
            raise ConfigError(f'position must have the shape of stamps {stamps.shape}, got '
                              f'{positions.shape}')
        state = np.array([self._z, self._last_stamp, 1.0 if self._initialized else 0.0,
                          self._last_position, self._x_t, self._u, self._w, self._zt,
                          self._last_rotation, self._wt], dtype=np.float64)
        params = np.array((*self._args, *self._tissue_args, self._config.needle_radius),
                          dtype=np.float64)  # bool -> 0/1
        n = stamps.shape[0]
        out = np.empty((n, 6), dtype=np.float64)
        flags = np.empty(n, dtype=np.int8)
        for a, b, deadband in count_runs(self._count, positions, params[DEADBAND_SLOT]):
            params[DEADBAND_SLOT] = deadband
            _COMPILED_DISPLACEMENT(stamps[a:b], velocity[a:b], positions[a:b], lengths[a:b],
                                   rotations[a:b], state, params, out[a:b], flags[a:b])
        self._z, self._last_stamp = float(state[0]), float(state[1])
        self._initialized = bool(state[2] != 0.0)
        self._last_position, self._x_t, self._u, self._w = (float(x) for x in state[3:7])
        self._zt, self._last_rotation, self._wt = (float(x) for x in state[7:10])
        return self._run(out, flags, lengths, out[:, 3].copy())


def count_runs(count: EncoderCount | None, positions: FloatArray, deadband: float
               ) -> list[tuple[int, int, float]]:
    """The samples as runs of one deadband ``(first, end, deadband)``, learning the count.

    ``count`` None: one run with ``deadband``; else the count learnt (it changes at a few
    samples: one kernel call per run).
    """
    n = positions.shape[0]
    if count is None:
        return [(0, n, deadband)]
    if n == 1:  # (a live sample)
        return [(0, 1, count.learn(float(positions[0])))]
    counts = count.learn_batch(positions)
    cuts = np.concatenate(([0], np.flatnonzero(np.diff(counts)) + 1, [n]))
    return [(int(a), int(b), float(counts[a])) for a, b in zip(cuts[:-1], cuts[1:], strict=True)
            if b > a]


def run(
    stamps: npt.ArrayLike,
    relative_velocity: npt.ArrayLike,
    contact_length: npt.ArrayLike,
    config: FrictionConfig | None = None,
    position: npt.ArrayLike | None = None,
    rotation: npt.ArrayLike | None = None,
) -> FrictionRun:
    """Run a fresh friction model over a recording (batch version of :meth:`~.update`).

    Args:
        stamps: Sample times [s], shape (n,).
        relative_velocity: v [m/s], shape (n,).
        contact_length: L [m], shape (n,) or scalar.
        config: Model parameters (defaults if omitted).
        position: Encoder insertion position [m] (``bristle_drive='displacement'``).
        rotation: The rotation joint's encoder position [rad] (None: none measured).

    Returns:
        Arrays identical to calling :meth:`FrictionModel.update` per sample.

    """
    return FrictionModel(config).process(stamps, relative_velocity, contact_length, position,
                                         rotation)
