"""LuGre-family needle-tissue friction models (002; math.md "LuGre family").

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

One implementation of each equation (plain scalar ``math`` code assembled by ``_build``) serves the
per-sample :meth:`FrictionModel.update` (run as Python) and the batch :func:`run` (the same
source compiled with numba when it is importable).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .params import ConfigError, ParameterConfig, check_range, param

try:  # numba is optional: without it the batch kernel runs as plain Python
    from numba import njit as _numba_njit
except ImportError:  # pragma: no cover - depends on the environment
    _numba_njit = None  # type: ignore[assignment]

__all__ = [
    'COMPILED',
    'CONTACT_MODES',
    'ConfigError',
    'ContactTracker',
    'FrictionConfig',
    'FrictionModel',
    'FrictionOutput',
    'FrictionRun',
    'MAX_GROWTH_EXPONENT',
    'MIN_CONTACT_LENGTH',
    'MODELS',
    'VELOCITY_SOURCES',
    'beta_iii_a',
    'beta_iii_b',
    'fit_karnopp',
    'model_i_force',
    'model_ii_steady_state',
    'normal_load_iii_a',
    'normal_load_iii_b',
    'plateau_intensity',
    'run',
    'stribeck',
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Accepted values of the ``model`` parameter, in kernel code order.
MODELS = ('I', 'II', 'III-A', 'III-B', 'karnopp')
CONTACT_MODES = ('fixed', 'tracked', 'detected')
VELOCITY_SOURCES = ('slow', 'fast')

#: Contact lengths [m] at or below this mean "no contact" (1 um: far below any real contact).
MIN_CONTACT_LENGTH = 1e-6
#: Largest exponential growth exp(|c| dt) applied in one step when c < 0 (the clamp takes over).
MAX_GROWTH_EXPONENT = 50.0

_MODEL_I = 0
_MODEL_II = 1
_MODEL_III_A = 2
_MODEL_III_B = 3
_MODEL_KARNOPP = 4

_REJECTED = 0
_UPDATED = 1
_RESET = 2

# Below this sigma0 L / g the Model I shape factor uses its series (avoids cancellation).
_SERIES_LIMIT = 1e-4


def _jit(function: Callable[..., Any]) -> Callable[..., Any]:
    """Compile with numba (cached) when available, else return the Python function."""
    if _numba_njit is None:
        return function  # pragma: no cover
    compiled: Callable[..., Any] = _numba_njit(cache=True)(function)
    return compiled


def _identity(function: Callable[..., Any]) -> Callable[..., Any]:
    """Return the function unchanged (the plain-Python 'compiler')."""
    return function


# --------------------------------------------------------------------------- leaf equations


def stribeck(v: float, mu_s: float, mu_c: float, alpha: float) -> float:
    """Stribeck curve g(v) = mu_c + (mu_s - mu_c) exp(-alpha |v|), gamma = 1 (math.md).

    Args:
        v: Relative velocity [m/s].
        mu_s: Normalised static friction [N].
        mu_c: Normalised Coulomb friction [N].
        alpha: Stribeck decay [s/m].

    Returns:
        g(v) [N].

    """
    return mu_c + (mu_s - mu_c) * math.exp(-alpha * abs(v))


def beta_iii_a(contact_length: float, lam: float, ramp_width: float) -> float:
    """Distribution term beta_1(L) of Model III-A (right trapezoid), 002 eq. 16 (corrected).

    ``(lambda+2) / ((lambda+1) L)`` for ``L <= w``, ``(lambda+2) w^lambda / ((lambda+2)
    L^(lambda+1) - w^(lambda+1))`` beyond (evaluated with ``r = w/L``, no overflow).

    Args:
        contact_length: L [m]; L <= 0 returns 0 (no contact).
        lam: Shape exponent lambda of psi = zeta^lambda [-].
        ramp_width: w [m].

    Returns:
        beta_1 [1/m].

    """
    if contact_length <= 0.0:
        return 0.0
    if contact_length <= ramp_width:
        return (lam + 2.0) / ((lam + 1.0) * contact_length)
    r = ramp_width / contact_length
    return (lam + 2.0) * math.pow(r, lam) / (
        contact_length * ((lam + 2.0) - math.pow(r, lam + 1.0))
    )


def beta_iii_b(contact_length: float, lam: float, ramp_width: float) -> float:
    """Distribution term beta_2(L) of Model III-B (isosceles trapezoid), 002 eq. 17.

    ``-2(lambda+2)(2^lambda-1) / ((2^(lambda+1)-1) L)`` for ``L <= 2w``, and
    ``-(lambda+2) ((L-w)^(lambda+1) + w^(lambda+1) - L^(lambda+1)) / ((L-w)^(lambda+2) +
    w^(lambda+2) - L^(lambda+2))`` beyond, evaluated with ``r = w/L`` and ``expm1``/``log1p``
    (no cancellation for L >> w).

    Args:
        contact_length: L [m]; L <= 0 returns 0 (no contact).
        lam: Shape exponent lambda [-].
        ramp_width: w [m].

    Returns:
        beta_2 [1/m] (negative).

    """
    if contact_length <= 0.0:
        return 0.0
    if contact_length <= 2.0 * ramp_width:
        return (
            -2.0 * (lam + 2.0) * (math.pow(2.0, lam) - 1.0)
            / ((math.pow(2.0, lam + 1.0) - 1.0) * contact_length)
        )
    r = ramp_width / contact_length
    log_rest = math.log1p(-r)
    numerator = math.expm1((lam + 1.0) * log_rest) + math.pow(r, lam + 1.0)
    denominator = math.expm1((lam + 2.0) * log_rest) + math.pow(r, lam + 2.0)
    return -(lam + 2.0) / contact_length * numerator / denominator


def normal_load_iii_a(contact_length: float, ramp_width: float, intensity: float) -> float:
    """Total normal load F_n(L) of the right trapezoid (III-A): ``f L^2/(2w)``, then ``f(L-w/2)``.

    Args:
        contact_length: L [m]; L <= 0 gives 0.
        ramp_width: w [m].
        intensity: Plateau intensity f [1/m] (normalised load per length).

    Returns:
        F_n [-] (normalised; 1 at the identification length).

    """
    if contact_length <= 0.0:
        return 0.0
    if contact_length <= ramp_width:
        return intensity * contact_length * contact_length / (2.0 * ramp_width)
    return intensity * (contact_length - 0.5 * ramp_width)


def normal_load_iii_b(contact_length: float, ramp_width: float, intensity: float) -> float:
    """Total normal load F_n(L) of the isosceles trapezoid (III-B): ``f L^2/(4w)``, ``f(L-w)``.

    Args:
        contact_length: L [m]; L <= 0 gives 0.
        ramp_width: w [m].
        intensity: Plateau intensity f [1/m].

    Returns:
        F_n [-].

    """
    if contact_length <= 0.0:
        return 0.0
    if contact_length <= 2.0 * ramp_width:
        return intensity * contact_length * contact_length / (4.0 * ramp_width)
    return intensity * (contact_length - ramp_width)


def _model_i_shape(x: float) -> float:
    """Model I bracket ``1 - (1 - exp(-x)) / x`` for x = sigma0 L / g >= 0 (0 at x = 0)."""
    if x <= 0.0:
        return 0.0
    if x < _SERIES_LIMIT:
        return x * (0.5 - x / 6.0)
    return 1.0 + math.expm1(-x) / x


def _sign(v: float) -> float:
    """Sign of v, 0 at v = 0."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


# --------------------------------------------------------------------------- composed kernels


class _Kernels(NamedTuple):
    """The model functions built with one compiler (see :func:`_build`)."""

    model_i: Callable[..., tuple[float, float]]
    bristle_step: Callable[..., tuple[float, float]]
    sample: Callable[..., tuple[int, float, float, float]]
    kernel: Callable[..., None]


def _build(jit: Callable[[Callable[..., Any]], Callable[..., Any]]) -> _Kernels:
    """Assemble the composed model functions from the leaf equations with one compiler.

    ``_build(_identity)`` gives the plain Python functions used per sample and by the public
    helpers; ``_build(_jit)`` the numba-compiled ones used by the batch kernel. Same source.
    """
    g_of = jit(stribeck)
    sign = jit(_sign)
    shape = jit(_model_i_shape)
    beta_a = jit(beta_iii_a)
    beta_b = jit(beta_iii_b)
    load_a = jit(normal_load_iii_a)
    load_b = jit(normal_load_iii_b)

    def model_i(
        v: float, length: float, sigma0: float, mu_s: float, mu_c: float, alpha: float
    ) -> tuple[float, float]:
        # 002 eq. 9 with F_n = 1, split as (mean bristle state z, force without sigma2 v):
        # z = sign(v) g/sigma0 [1 - g/(sigma0 L) (1 - exp(-sigma0 L/g))], F = sigma0 z.
        g = g_of(v, mu_s, mu_c, alpha)
        z = sign(v) * g / sigma0 * shape(sigma0 * length / g)
        return z, sigma0 * z

    def bristle_step(
        z: float, v: float, dt: float, beta: float, sigma0: float, g: float, z_max: float
    ) -> tuple[float, float]:
        # Exact update of dz/dt = v - c z, c = sigma0 |v|/g - beta v, v held over dt (math.md);
        # returns (z, dz/dt at the end of the step). |z| <= z_max (LuGre invariant set).
        c = sigma0 * abs(v) / g - beta * v
        x = c * dt
        if x < -MAX_GROWTH_EXPONENT:
            x = -MAX_GROWTH_EXPONENT
            dt = x / c
        if x == 0.0:
            z_new = z + v * dt
        else:
            z_new = z * math.exp(-x) - v * dt * math.expm1(-x) / x
        if z_new > z_max:
            z_new = z_max
            z_dot = v - c * z_new
            if z_dot > 0.0:  # held at the bound, not pushed through it
                z_dot = 0.0
        elif z_new < -z_max:
            z_new = -z_max
            z_dot = v - c * z_new
            if z_dot < 0.0:
                z_dot = 0.0
        else:
            z_dot = v - c * z_new
        return z_new, z_dot

    model_i_k = jit(model_i)
    step_k = jit(bristle_step)

    def sample(
        z: float,
        last_stamp: float,
        initialized: bool,
        stamp: float,
        v: float,
        length: float,
        model: int,
        sigma0: float,
        sigma1: float,
        sigma2: float,
        mu_s: float,
        mu_c: float,
        alpha: float,
        lam: float,
        ramp_width: float,
        intensity: float,
        coulomb: float,
        viscous: float,
    ) -> tuple[int, float, float, float]:
        # One friction sample: returns (status, z, force, normal_load); status 0 = rejected
        # (z returned unchanged), 1 = updated, 2 = (re)started with dt = 0.
        if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(length)):
            return _REJECTED, z, 0.0, 0.0
        status = _UPDATED
        dt = stamp - last_stamp
        if not initialized or dt < 0.0:
            status = _RESET
            dt = 0.0
            z = 0.0
        if length <= MIN_CONTACT_LENGTH:
            return status, 0.0, 0.0, 0.0
        if model == _MODEL_KARNOPP:
            return status, 0.0, coulomb * sign(v) + viscous * v, 1.0
        if model == _MODEL_I:
            z_mean, force = model_i_k(v, length, sigma0, mu_s, mu_c, alpha)
            return status, z_mean, force + sigma2 * v, 1.0
        if model == _MODEL_III_A:
            beta = beta_a(length, lam, ramp_width)
            load = load_a(length, ramp_width, intensity)
        elif model == _MODEL_III_B:
            beta = beta_b(length, lam, ramp_width)
            load = load_b(length, ramp_width, intensity)
        else:
            beta = 0.0
            load = 1.0
        g = g_of(v, mu_s, mu_c, alpha)
        z, z_dot = step_k(z, v, dt, beta, sigma0, g, mu_s / sigma0)
        # 002 eq. 11/19: F = F_n (sigma0 z + sigma1 dz/dt + sigma2 v).
        return status, z, load * (sigma0 * z + sigma1 * z_dot + sigma2 * v), load

    sample_k = jit(sample)

    def kernel(
        stamps: FloatArray,
        velocities: FloatArray,
        lengths: FloatArray,
        state: FloatArray,
        params: FloatArray,
        out: FloatArray,
        flags: npt.NDArray[np.int8],
    ) -> None:
        # Batch loop over sample. state = [z, last_stamp, initialized] (in place); params =
        # [model, sigma0, sigma1, sigma2, mu_s, mu_c, alpha, lambda, w, f, C, B];
        # out = (n, 3) force, bristle_state, normal_load; flags = status.
        z = state[0]
        last_stamp = state[1]
        initialized = state[2] != 0.0
        model = int(params[0])
        for i in range(stamps.shape[0]):
            status, z, force, load = sample_k(
                z, last_stamp, initialized, stamps[i], velocities[i], lengths[i], model,
                params[1], params[2], params[3], params[4], params[5], params[6], params[7],
                params[8], params[9], params[10], params[11],
            )
            flags[i] = status
            if status == _REJECTED:
                out[i, 0] = math.nan
                out[i, 1] = math.nan
                out[i, 2] = math.nan
                continue
            last_stamp = stamps[i]
            initialized = True
            out[i, 0] = force
            out[i, 1] = z
            out[i, 2] = load
        state[0] = z
        state[1] = last_stamp
        state[2] = 1.0 if initialized else 0.0

    return _Kernels(model_i_k, step_k, sample_k, jit(kernel))


_PY = _build(_identity)
_COMPILED_KERNEL = _build(_jit).kernel

#: True when the batch kernel is numba-compiled (False: it runs as plain Python).
COMPILED = _numba_njit is not None


# --------------------------------------------------------------------------- public helpers


def plateau_intensity(model: str, reference_length: float, ramp_width: float) -> float:
    """Plateau intensity f [1/m] such that ``F_n(reference_length) = 1``.

    Args:
        model: One of :data:`MODELS`; models other than III-A/III-B have F_n = 1 and give 1.0.
        reference_length: Identification contact length L_id [m] (> 0).
        ramp_width: w [m] (> 0).

    Returns:
        f [1/m] (1.0 for models with a constant load).

    """
    if model == 'III-A':
        return 1.0 / normal_load_iii_a(reference_length, ramp_width, 1.0)
    if model == 'III-B':
        return 1.0 / normal_load_iii_b(reference_length, ramp_width, 1.0)
    return 1.0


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
    _, force = _PY.model_i(v, contact_length, sigma0, mu_s, mu_c, alpha)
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
    return normal_load * (_sign(v) * stribeck(v, mu_s, mu_c, alpha) + sigma2 * v)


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


# --------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class FrictionConfig(ParameterConfig):
    """Parameters of the friction estimator node (``friction_estimator``).

    Defaults: Model III-B, 002 Table 4 case 1 (needle A, tissue A), lambda = 5, w = 2.5 mm,
    identification through a 76 mm phantom. The paper does not tabulate its Karnopp fit; the
    default ``C = mu_c``, ``B = sigma2`` is the sliding asymptote of the same curve. Each
    field's unit, range and description are its :func:`~.params.param` schema entry
    (``FrictionConfig.schema()``; tabulated in ``docs/parameters.md``).
    """

    model: str = param('III-B', '', 'Friction model.', choices=MODELS)
    sigma0: float = param(1203.0, 'N/m', 'Bristle stiffness sigma0.', low=0.0, low_open=True)
    sigma1: float = param(374.0, 'N s/m', 'Bristle damping sigma1.', low=0.0)
    sigma2: float = param(14.0, 'N s/m', 'Viscous coefficient sigma2.', low=0.0)
    mu_s: float = param(0.788, 'N', 'Normalised static friction (>= mu_c).', low=0.0)
    mu_c: float = param(0.033, 'N', 'Normalised Coulomb friction.', low=0.0, low_open=True,
                        reason='g(v) >= mu_c divides sigma0 |v|')
    alpha: float = param(88.0, 's/m', 'Stribeck decay.', low=0.0)
    shape_exponent: float = param(5.0, '-', 'lambda of the load profile psi = zeta^lambda.',
                                  low=0.0, low_open=True, name='lambda')
    ramp_width: float = param(0.0025, 'm', 'Ramp width w of the load profile.',
                              low=0.0, low_open=True)
    reference_length: float = param(0.076, 'm', 'L_id: contact length at which F_n = 1 '
                                    '(III-A, III-B).', low=0.0, low_open=True)
    karnopp_coulomb: float = param(0.033, 'N', 'Coulomb level C of the Karnopp model.', low=0.0)
    # any sign: a least-squares fit over a strong Stribeck drop can give B < 0 (002)
    karnopp_viscous: float = param(14.0, 'N s/m', 'Viscous slope B of the Karnopp model '
                                   '(any sign).')
    contact_mode: str = param('fixed', '', "'fixed' (contact_length), 'tracked' (from the "
                              "position and entry_position) or 'detected' (entry from the first "
                              'puncture the cutting estimator reports).', choices=CONTACT_MODES)
    contact_length: float = param(0.076, 'm', "Contact length in 'fixed' mode "
                                  "(> 1e-6 m when 'fixed').", low=0.0)
    entry_position: float = param(0.0, 'm', 'Insertion position at which the tip reaches the '
                                  'tissue surface.')
    tissue_thickness: float = param(0.076, 'm', 'Tissue thickness along the path; '
                                    '0 = semi-infinite.', low=0.0, reason='0 = semi-infinite')
    velocity_source: str = param('slow', '', "Observer output driving the model: 'slow' (v_s, "
                                 "relative velocity) or 'fast' (v_f).", choices=VELOCITY_SOURCES)

    def __post_init__(self) -> None:
        """Validate and normalise the whole set (raises ConfigError)."""
        self.validate_schema()
        check_range('mu_s', self.mu_s, at_least=self.mu_c,
                    reason=f'static friction must be >= mu_c={self.mu_c}')
        if self.contact_mode == 'fixed' and not self.contact_length > MIN_CONTACT_LENGTH:
            raise ConfigError(
                f'contact_length={self.contact_length}: must be > {MIN_CONTACT_LENGTH} '
                "when contact_mode='fixed' (a zero fixed contact gives no friction)"
            )

    @property
    def model_code(self) -> int:
        """Index of the model in :data:`MODELS` (the kernel's model code)."""
        return MODELS.index(self.model)

    @property
    def intensity(self) -> float:
        """Plateau intensity f [1/m] giving ``F_n(reference_length) = 1``."""
        return plateau_intensity(self.model, self.reference_length, self.ramp_width)


# --------------------------------------------------------------------------- runtime classes


class FrictionOutput(NamedTuple):
    """One friction sample.

    Attributes:
        force: Friction force F_f [N], with the sign of the motion it resists.
        bristle_state: Mean bristle deflection z [m].
        normal_load: Normalised normal load F_n [-].
        contact_length: Contact length L [m] used.
        relative_velocity: Relative velocity v [m/s] used.

    """

    force: float
    bristle_state: float
    normal_load: float
    contact_length: float
    relative_velocity: float


class FrictionRun(NamedTuple):
    """Batch friction output, one entry per input sample (NaN where ``valid`` is False)."""

    force: FloatArray
    bristle_state: FloatArray
    normal_load: FloatArray
    contact_length: FloatArray
    relative_velocity: FloatArray
    reset: BoolArray
    valid: BoolArray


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
        self._sample = _PY.sample
        self.reset()

    @property
    def config(self) -> FrictionConfig:
        """The model's parameters."""
        return self._config

    @property
    def bristle_state(self) -> float:
        """Current mean bristle deflection z [m]."""
        return self._z

    def reset(self) -> None:
        """Clear the state; the next sample starts with z = 0 and dt = 0."""
        self._z = 0.0
        self._last_stamp = 0.0
        self._initialized = False

    def update(
        self, stamp: float, relative_velocity: float, contact_length: float
    ) -> FrictionOutput | None:
        """Advance the model to ``stamp`` with the velocity held since the previous sample.

        Args:
            stamp: Sample time [s].
            relative_velocity: Needle-tissue relative velocity v [m/s].
            contact_length: Shaft length in contact L [m] (see :class:`ContactTracker`).

        Returns:
            The estimate, or ``None`` if an input is NaN/inf (state untouched).

        """
        status, z, force, load = self._sample(
            self._z, self._last_stamp, self._initialized, stamp, relative_velocity,
            contact_length, *self._args,
        )
        if status == _REJECTED:
            return None
        self._z = z
        self._last_stamp = stamp
        self._initialized = True
        return FrictionOutput(
            force, z, load, contact_length if contact_length > 0.0 else 0.0, relative_velocity
        )

    def process(
        self,
        stamps: npt.ArrayLike,
        relative_velocity: npt.ArrayLike,
        contact_length: npt.ArrayLike,
    ) -> FrictionRun:
        """Process a batch, continuing from (and updating) the current state.

        Args:
            stamps: Sample times [s], shape (n,).
            relative_velocity: v [m/s], shape (n,).
            contact_length: L [m], shape (n,) or a scalar (broadcast).

        Returns:
            Arrays identical to calling :meth:`update` per sample.

        Raises:
            ConfigError: If the shapes do not match.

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
        state = np.array(
            [self._z, self._last_stamp, 1.0 if self._initialized else 0.0], dtype=np.float64
        )
        params = np.array(self._args, dtype=np.float64)
        n = stamp_array.shape[0]
        out = np.empty((n, 3), dtype=np.float64)
        flags = np.empty(n, dtype=np.int8)
        _COMPILED_KERNEL(stamp_array, velocity_array, length_array, state, params, out, flags)
        self._z = float(state[0])
        self._last_stamp = float(state[1])
        self._initialized = bool(state[2] != 0.0)
        valid = flags != _REJECTED
        return FrictionRun(
            force=out[:, 0].copy(),
            bristle_state=out[:, 1].copy(),
            normal_load=out[:, 2].copy(),
            contact_length=np.where(valid, np.maximum(length_array, 0.0), np.nan),
            relative_velocity=np.where(valid, velocity_array, np.nan),
            reset=flags == _RESET,
            valid=valid,
        )


def run(
    stamps: npt.ArrayLike,
    relative_velocity: npt.ArrayLike,
    contact_length: npt.ArrayLike,
    config: FrictionConfig | None = None,
) -> FrictionRun:
    """Run a fresh friction model over a recording (batch version of :meth:`~.update`).

    Args:
        stamps: Sample times [s], shape (n,).
        relative_velocity: v [m/s], shape (n,).
        contact_length: L [m], shape (n,) or scalar.
        config: Model parameters (defaults if omitted).

    Returns:
        Arrays identical to calling :meth:`FrictionModel.update` per sample.

    """
    return FrictionModel(config).process(stamps, relative_velocity, contact_length)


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
