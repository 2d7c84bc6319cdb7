"""Scalar equations and batch kernel of the LuGre-family friction models (see :mod:`.friction`).

Plain module-level functions: run as they are by the per-sample path of the papers' models
(:meth:`.friction.FrictionModel.update`), and compiled (:mod:`.jit`) for the batch kernels
:data:`KERNEL`, :data:`KERNEL_DISPLACEMENT`, the bank's :data:`BANK_DISPLACEMENT` and the
per-sample displacement-driven update :data:`SAMPLE_DISPLACEMENT`. One source for all.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from ..compiled.jit import compile_family

#: Contact lengths [m] at or below this mean "no contact" (1 um: far below any real contact).
MIN_CONTACT_LENGTH = 1e-6
#: Largest exponential growth exp(|c| dt) applied in one step when c < 0 (the clamp takes over).
MAX_GROWTH_EXPONENT = 50.0

# Model codes, in the order of friction_config.MODELS.
MODEL_I = 0
MODEL_II = 1
MODEL_III_A = 2
MODEL_III_B = 3
MODEL_KARNOPP = 4

# Sample status codes.
REJECTED = 0
UPDATED = 1
RESET = 2

# Below this sigma0 L / g the Model I shape factor uses its series (avoids cancellation).
_SERIES_LIMIT = 1e-4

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


def sign_of(v: float) -> float:
    """Sign of v, 0 at v = 0."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


# --------------------------------------------------------------------------- composed kernels


def _model_i(
    v: float, length: float, sigma0: float, mu_s: float, mu_c: float, alpha: float
) -> tuple[float, float]:
    # 002 eq. 9 with F_n = 1, split as (mean bristle state z, force without sigma2 v):
    # z = sign(v) g/sigma0 [1 - g/(sigma0 L) (1 - exp(-sigma0 L/g))], F = sigma0 z.
    g = stribeck(v, mu_s, mu_c, alpha)
    z = sign_of(v) * g / sigma0 * _model_i_shape(sigma0 * length / g)
    return z, sigma0 * z


def _distribution(model: int, length: float, lam: float, ramp_width: float, intensity: float
                  ) -> tuple[float, float]:
    # (beta(L), F_n(L)) of the model's load profile: III-A, III-B; 0 and 1 for Model II.
    if model == MODEL_III_A:
        return beta_iii_a(length, lam, ramp_width), normal_load_iii_a(length, ramp_width,
                                                                      intensity)
    if model == MODEL_III_B:
        return beta_iii_b(length, lam, ramp_width), normal_load_iii_b(length, ramp_width,
                                                                      intensity)
    return 0.0, 1.0


def bristle_step(
    z: float, v: float, dt: float, beta: float, sigma0: float, g: float, z_max: float
) -> tuple[float, float]:
    """One step of the bristle state: ``(z, dz/dt)`` at its end (math.md, exact update)."""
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


def _norm(a: float, b: float) -> float:
    # |(a, b)|: sqrt(a^2 + b^2) rounds alike in Python and compiled (their hypot does not)
    return math.sqrt(a * a + b * b)


def bristle_step_vector(
    z: float, zt: float, v: float, vt: float, dt: float, beta: float, sigma0: float, g: float,
    z_max: float,
) -> tuple[float, float, float, float]:
    """:func:`bristle_step` for the vector bristle (math.md): ``(z, zt, dz/dt, dzt/dt)``.

    Slip ``u = (v, vt)`` held over dt, one ``c = sigma0 |u| / g - beta v`` for both components
    (the transport acts along the shaft); ``|z| <= z_max`` on the vector.
    """
    c = sigma0 * _norm(v, vt) / g - beta * v
    x = c * dt
    if x < -MAX_GROWTH_EXPONENT:
        x = -MAX_GROWTH_EXPONENT
        dt = x / c
    if x == 0.0:
        z_new = z + v * dt
        zt_new = zt + vt * dt
    else:
        shape = -math.expm1(-x) / x
        decay = math.exp(-x)
        z_new = z * decay + v * dt * shape
        zt_new = zt * decay + vt * dt * shape
    magnitude = _norm(z_new, zt_new)
    if magnitude > z_max:
        z_new *= z_max / magnitude
        zt_new *= z_max / magnitude
        magnitude = z_max
    z_dot = v - c * z_new
    zt_dot = vt - c * zt_new
    if magnitude >= z_max and z_dot * z_new + zt_dot * zt_new > 0.0:
        z_dot = zt_dot = 0.0  # held at the bound, not pushed through it
    return z_new, zt_new, z_dot, zt_dot


def spin_slip(rotation: float, last_rotation: float, wt: float, dt: float, restart: bool,
              radius: float, velocity_tau: float) -> tuple[float, float, float]:
    """The tangential slip from the rotation encoder: ``(ds [m], omega r [m/s], theta [rad])``.

    ``ds = r (theta - theta_prev)``, its rate through the low-pass ``velocity_tau`` (0: raw).
    No radius, no rotation (NaN) or a restart: no slip, the rate restarts at 0.
    """
    if radius <= 0.0 or not math.isfinite(rotation):
        return 0.0, 0.0, math.nan
    if restart or not math.isfinite(last_rotation):
        return 0.0, 0.0, rotation
    ds = radius * (rotation - last_rotation)
    if dt > 0.0:
        if velocity_tau > 0.0:
            decay = math.exp(-dt / velocity_tau)
            wt = decay * wt + (1.0 - decay) * ds / dt
        else:
            wt = ds / dt
    return ds, wt, rotation


def _sample(
    z: float, last_stamp: float, initialized: bool, stamp: float, v: float, length: float,
    model: int, sigma0: float, sigma1: float, sigma2: float, mu_s: float, mu_c: float,
    alpha: float, lam: float, ramp_width: float, intensity: float, coulomb: float, viscous: float,
    zt: float, last_rotation: float, wt: float, rotation: float, radius: float,
    velocity_tau: float,
) -> tuple[int, float, float, float, float, float, float, float]:
    # One friction sample -> (status, z, force, normal_load, zt, tangential force,
    # last_rotation, wt); status REJECTED (state unchanged), UPDATED, RESET (dt = 0). The spin's
    # state (spin_slip): with no tangential slip (and zt = 0) exactly the 1-D model.
    if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(length)):
        return REJECTED, z, 0.0, 0.0, zt, 0.0, last_rotation, wt
    status = UPDATED
    dt = stamp - last_stamp
    restart = not initialized or dt < 0.0
    if restart:
        status, dt, z, zt = RESET, 0.0, 0.0, 0.0
    _, wt, last_rotation = spin_slip(rotation, last_rotation, wt, dt, restart, radius,
                                     velocity_tau)
    vt = wt
    if length <= MIN_CONTACT_LENGTH:
        return status, 0.0, 0.0, 0.0, 0.0, 0.0, last_rotation, wt
    if model == MODEL_KARNOPP:  # the static models take no spin (the papers' benchmarks)
        return status, 0.0, coulomb * sign_of(v) + viscous * v, 1.0, 0.0, 0.0, last_rotation, wt
    if model == MODEL_I:
        z_mean, force = _model_i(v, length, sigma0, mu_s, mu_c, alpha)
        return status, z_mean, force + sigma2 * v, 1.0, 0.0, 0.0, last_rotation, wt
    beta, load = _distribution(model, length, lam, ramp_width, intensity)
    if vt == 0.0 and zt == 0.0:
        g = stribeck(v, mu_s, mu_c, alpha)
        z, z_dot = bristle_step(z, v, dt, beta, sigma0, g, mu_s / sigma0)
        # 002 eq. 11/19: F = F_n (sigma0 z + sigma1 dz/dt + sigma2 v).
        return (status, z, load * (sigma0 * z + sigma1 * z_dot + sigma2 * v), load, 0.0, 0.0,
                last_rotation, wt)
    g = stribeck(_norm(v, vt), mu_s, mu_c, alpha)
    z, zt, z_dot, zt_dot = bristle_step_vector(z, zt, v, vt, dt, beta, sigma0, g,
                                               mu_s / sigma0)
    return (status, z, load * (sigma0 * z + sigma1 * z_dot + sigma2 * v), load, zt,
            load * (sigma0 * zt + sigma1 * zt_dot + sigma2 * vt), last_rotation, wt)


def _kernel(
    stamps: FloatArray, velocities: FloatArray, lengths: FloatArray, rotations: FloatArray,
    state: FloatArray, params: FloatArray, out: FloatArray, flags: npt.NDArray[np.int8],
) -> None:
    # Batch loop over sample. rotations [rad] (NaN: none); state = [z, last_stamp, initialized,
    # zt, last_rotation, wt] (in place); params = [model, sigma0, sigma1, sigma2, mu_s, mu_c,
    # alpha, lambda, w, f, C, B, radius, velocity_tau]; out = (n, 5) force, bristle_state,
    # normal_load, tangential force, tangential slip velocity; flags = status.
    z, last_stamp, initialized = state[0], state[1], state[2] != 0.0
    zt, last_rotation, wt = state[3], state[4], state[5]
    model = int(params[0])
    for i in range(stamps.shape[0]):
        status, z, force, load, zt, force_t, last_rotation, wt = _sample(
            z, last_stamp, initialized, stamps[i], velocities[i], lengths[i], model,
            params[1], params[2], params[3], params[4], params[5], params[6], params[7],
            params[8], params[9], params[10], params[11], zt, last_rotation, wt, rotations[i],
            params[12], params[13],
        )
        flags[i] = status
        if status == REJECTED:
            out[i, :] = math.nan
            continue
        last_stamp, initialized = stamps[i], True
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = force, z, load, force_t, wt
    state[0], state[1], state[2] = z, last_stamp, 1.0 if initialized else 0.0
    state[3], state[4], state[5] = zt, last_rotation, wt


# --------------------------------------------------------------------------- displacement drive
# Beyond the papers: the bristle state follows the encoder displacement (no lag); optionally the
# tissue is a massless Kelvin-Voigt body (k_t, c_t) dragged by the friction.

#: Newton iterations of the tissue-velocity solve at most.
TISSUE_ITERATIONS = 30
#: Tissue-velocity tolerance [m/s] of the solve.
TISSUE_TOLERANCE = 1e-12


def _displacement_force(
    z: float, dr: float, vr: float, dt: float, rate_by_step: bool, beta: float, load: float,
    sigma0: float, sigma1: float, sigma2: float, mu_s: float, mu_c: float, alpha: float,
    zt: float, ds: float, vt: float,
) -> tuple[float, float, float, float]:
    # The bristle over a relative displacement dr (math.md, displacement form), g held; dz/dt
    # the state's own step (rate_by_step, dt > 0) or from vr; spinning: the vector step over
    # (dr, ds) (ds = vt = zt = 0: exactly 1-D). Returns (z, force, zt, tangential force).
    z_max = mu_s / sigma0
    if ds == 0.0 and vt == 0.0 and zt == 0.0:
        g = stribeck(vr, mu_s, mu_c, alpha)
        z_new, _ = bristle_step(z, dr, 1.0, beta, sigma0, g, z_max)
        if rate_by_step and dt > 0.0:
            z_dot = (z_new - z) / dt
        else:
            z_dot = vr - (sigma0 * abs(vr) / g - beta * vr) * z_new
            if (z_new >= z_max and z_dot > 0.0) or (z_new <= -z_max and z_dot < 0.0):
                z_dot = 0.0  # held at the bound, not pushed through it
        return z_new, load * (sigma0 * z_new + sigma1 * z_dot + sigma2 * vr), 0.0, 0.0
    g = stribeck(_norm(vr, vt), mu_s, mu_c, alpha)
    z_new, zt_new, _, _ = bristle_step_vector(z, zt, dr, ds, 1.0, beta, sigma0, g, z_max)
    if rate_by_step and dt > 0.0:
        z_dot, zt_dot = (z_new - z) / dt, (zt_new - zt) / dt
    else:
        c = sigma0 * _norm(vr, vt) / g - beta * vr
        z_dot = vr - c * z_new
        zt_dot = vt - c * zt_new
        if _norm(z_new, zt_new) >= z_max and z_dot * z_new + zt_dot * zt_new > 0.0:
            z_dot = zt_dot = 0.0  # held at the bound, not pushed through it
    return (z_new, load * (sigma0 * z_new + sigma1 * z_dot + sigma2 * vr), zt_new,
            load * (sigma0 * zt_new + sigma1 * zt_dot + sigma2 * vt))


def _tissue_residual(
    u: float, z: float, dx: float, v: float, dt: float, rate_by_step: bool, x_t: float,
    k_t: float, c_t: float, beta: float, load: float, sigma0: float, sigma1: float,
    sigma2: float, mu_s: float, mu_c: float, alpha: float, zt: float, ds: float, vt: float,
) -> tuple[float, float, float, float, float]:
    # Massless Kelvin-Voigt tissue moving at u (axially) over the step: k_t (x_t + u dt) + c_t u
    # = F_f of the relative motion dx - u dt, v - u. Returns (residual [N], z, F, zt, F_t).
    z_new, force, zt_new, force_t = _displacement_force(
        z, dx - u * dt, v - u, dt, rate_by_step, beta, load, sigma0, sigma1, sigma2, mu_s,
        mu_c, alpha, zt, ds, vt)
    return k_t * (x_t + u * dt) + c_t * u - force, z_new, force, zt_new, force_t


def _sample_displacement(
    z: float, last_stamp: float, initialized: bool, last_position: float, x_t: float, u: float,
    w: float, stamp: float, v: float, position: float, length: float, model: int, sigma0: float,
    sigma1: float, sigma2: float, mu_s: float, mu_c: float, alpha: float, lam: float,
    ramp_width: float, intensity: float, coulomb: float, viscous: float, k_t: float, c_t: float,
    deadband: float, rate_by_step: bool, engaged_length: float, velocity_tau: float, zt: float,
    last_rotation: float, wt: float, rotation: float, radius: float,
) -> tuple[int, float, float, float, float, float, float, float, float, float, float, float]:
    # One sample of the displacement-driven model -> (status, z, force, normal_load, x_t, u, y,
    # w, zt, tangential force, last_rotation, wt); v the needle velocity, y the encoder position
    # through a play operator of width deadband (a dither within one count is no motion).
    # velocity_tau > 0: the velocity terms take w, dy/dt through a first-order low-pass (exact
    # for dy/dt held over the step), starting at v. Models I and Karnopp: as _sample. Spinning:
    # rotation [rad] (NaN: none) and radius [m] (0: none) give the tangential slip (spin_slip).
    if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(length)
            and math.isfinite(position)):
        return REJECTED, z, 0.0, 0.0, x_t, u, last_position, w, zt, 0.0, last_rotation, wt
    status = UPDATED
    dt = stamp - last_stamp
    half = 0.5 * deadband
    y = last_position
    if position > y + half:
        y = position - half
    elif position < y - half:
        y = position + half
    dx = y - last_position
    restart = not initialized or dt < 0.0
    if restart:
        status, dt, dx, y, w = RESET, 0.0, 0.0, position, v
        z = x_t = u = zt = 0.0
    if velocity_tau > 0.0:
        if dt > 0.0:
            decay = math.exp(-dt / velocity_tau)
            w = decay * w + (1.0 - decay) * dx / dt
        v = w
    ds, wt, last_rotation = spin_slip(rotation, last_rotation, wt, dt, restart, radius,
                                      velocity_tau)
    vt = wt
    if model == MODEL_KARNOPP or model == MODEL_I:
        status_s, z_s, force_s, load_s, _, _, _, _ = _sample(
            0.0, 0.0, True, 0.0, v, length, model, sigma0, sigma1, sigma2, mu_s, mu_c, alpha,
            lam, ramp_width, intensity, coulomb, viscous, 0.0, math.nan, 0.0, math.nan, 0.0, 0.0)
        return status, z_s, force_s, load_s, 0.0, 0.0, y, w, 0.0, 0.0, last_rotation, wt
    if length <= MIN_CONTACT_LENGTH:
        # no contact: the bristles let go, the tissue relaxes freely (c_t u + k_t x = 0)
        if c_t > 0.0:
            x_t = x_t * math.exp(-k_t * dt / c_t)
        return status, 0.0, 0.0, 0.0, x_t, 0.0, y, w, 0.0, 0.0, last_rotation, wt
    loaded = length
    if c_t > 0.0 and engaged_length > 0.0 and length < engaged_length:
        # the tip inside: the surface moved with the tissue (x_t), so the shaft in contact is
        # the geometric length less x_t (through a slab both faces move: no change); only the
        # tissue along the shaft is dragged (k_t, c_t are those of engaged_length)
        loaded = min(max(length - x_t, MIN_CONTACT_LENGTH), engaged_length)
        k_t = k_t * length / engaged_length
        c_t = c_t * length / engaged_length
    beta, load = _distribution(model, loaded, lam, ramp_width, intensity)
    if c_t <= 0.0:  # rigid tissue: the relative motion is the needle's
        z_new, force, zt_new, force_t = _displacement_force(
            z, dx, v, dt, rate_by_step, beta, load, sigma0, sigma1, sigma2, mu_s, mu_c, alpha,
            zt, ds, vt)
        return status, z_new, force, load, 0.0, 0.0, y, w, zt_new, force_t, last_rotation, wt
    # Newton (difference-quotient slope) on the tissue velocity from the previous one; the
    # residual grows with u, its slope taken >= c_t: steps that stay near the previous motion.
    r, z_new, force, zt_new, force_t = _tissue_residual(
        u, z, dx, v, dt, rate_by_step, x_t, k_t, c_t, beta, load, sigma0, sigma1, sigma2, mu_s,
        mu_c, alpha, zt, ds, vt)
    for _ in range(TISSUE_ITERATIONS):
        h = 1e-7 + 1e-6 * abs(u)
        r_h, _, _, _, _ = _tissue_residual(
            u + h, z, dx, v, dt, rate_by_step, x_t, k_t, c_t, beta, load, sigma0, sigma1,
            sigma2, mu_s, mu_c, alpha, zt, ds, vt)
        slope = (r_h - r) / h
        if slope < c_t + 1e-12:  # a safeguard: the residual's slope is >= c_t
            slope = c_t + 1e-12
        step = r / slope
        u = u - step
        r, z_new, force, zt_new, force_t = _tissue_residual(
            u, z, dx, v, dt, rate_by_step, x_t, k_t, c_t, beta, load, sigma0, sigma1, sigma2,
            mu_s, mu_c, alpha, zt, ds, vt)
        if abs(step) <= TISSUE_TOLERANCE:
            break
    return (status, z_new, force, load, x_t + u * dt, u, y, w, zt_new, force_t, last_rotation,
            wt)


def _kernel_displacement(
    stamps: FloatArray, velocities: FloatArray, positions: FloatArray, lengths: FloatArray,
    rotations: FloatArray, state: FloatArray, params: FloatArray, out: FloatArray,
    flags: npt.NDArray[np.int8],
) -> None:
    # Batch loop over _sample_displacement. state = [z, last_stamp, initialized, last_position,
    # x_t, u, w, zt, last_rotation, wt] (in place); params = [model, sigma0, sigma1, sigma2,
    # mu_s, mu_c, alpha, lambda, w, f, C, B, k_t, c_t, deadband, rate_by_step, engaged_length,
    # velocity_tau, radius]; out (n, 6): force, z, load, velocity used - u, F_t, slip rate.
    z, last_stamp, initialized = state[0], state[1], state[2] != 0.0
    last_position, x_t, u, w = state[3], state[4], state[5], state[6]
    zt, last_rotation, wt = state[7], state[8], state[9]
    model = int(params[0])
    encoder = params[17] > 0.0
    for i in range(stamps.shape[0]):
        status, z, force, load, x_t, u, y, w, zt, force_t, last_rotation, wt = \
            _sample_displacement(
                z, last_stamp, initialized, last_position, x_t, u, w, stamps[i], velocities[i],
                positions[i], lengths[i], model, params[1], params[2], params[3], params[4],
                params[5], params[6], params[7], params[8], params[9], params[10], params[11],
                params[12], params[13], params[14], params[15] != 0.0, params[16], params[17],
                zt, last_rotation, wt, rotations[i], params[18],
            )
        flags[i] = status
        if status == REJECTED:
            out[i, :] = math.nan
            continue
        last_stamp, last_position, initialized = stamps[i], y, True
        out[i, 0], out[i, 1], out[i, 2] = force, z, load
        out[i, 3] = (w if encoder else velocities[i]) - u
        out[i, 4], out[i, 5] = force_t, wt
    state[0], state[1], state[2] = z, last_stamp, 1.0 if initialized else 0.0
    state[3], state[4], state[5], state[6] = last_position, x_t, u, w
    state[7], state[8], state[9] = zt, last_rotation, wt


def _bank_displacement(
    stamps: FloatArray, velocities: FloatArray, positions: FloatArray, lengths: FloatArray,
    rotations: FloatArray, states: FloatArray, params: FloatArray, out: FloatArray,
    flags: npt.NDArray[np.int8],
) -> None:
    # The tissue bank's hypotheses on the same samples in one call: _kernel_displacement per
    # row of states (H, 10) and params (H, 19), into out (H, n, 6) and flags (H, n).
    for h in range(states.shape[0]):
        _kernel_displacement(stamps, velocities, positions, lengths, rotations, states[h],
                             params[h], out[h], flags[h])


#: The compiled family (numba dispatchers; the Python functions without numba).
_COMPILED = compile_family(globals(), (
    'stribeck', 'sign_of', '_model_i_shape', 'beta_iii_a', 'beta_iii_b', 'normal_load_iii_a',
    'normal_load_iii_b', '_model_i', '_distribution', 'bristle_step', '_norm',
    'bristle_step_vector', 'spin_slip', '_sample', '_kernel', '_displacement_force',
    '_tissue_residual', '_sample_displacement', '_kernel_displacement', '_bank_displacement'))
#: The batch kernel, compiled: ``KERNEL(stamps, velocities, lengths, state, params, out, flags)``.
KERNEL = _COMPILED['_kernel']
#: The displacement-driven batch kernel, compiled (see :func:`_kernel_displacement`).
KERNEL_DISPLACEMENT = _COMPILED['_kernel_displacement']
#: It for every hypothesis of the tissue bank in one call, compiled (:func:`_bank_displacement`).
BANK_DISPLACEMENT = _COMPILED['_bank_displacement']
#: The per-sample function of the papers' models, plain Python (no dispatch overhead).
SAMPLE = _sample
#: The per-sample displacement-driven function, compiled: its tissue solve iterates, and a
#: compiled call (~7 us) beats the Python one (~40 us) despite the dispatch.
SAMPLE_DISPLACEMENT = _COMPILED['_sample_displacement']
#: Model I split as (mean bristle state z, force without sigma2 v), plain Python.
MODEL_I_SPLIT = _model_i


def load_sample_displacement() -> None:
    """Load the compiled per-sample update at a node's start, not at its first sample (~0.5 s)."""
    SAMPLE_DISPLACEMENT(0.0, 0.0, True, 0.0, 0.0, 0.0, 0.0, 1e-3, 1e-3, 1e-6, 0.05,
                        MODEL_III_B, 1203.0, 374.0, 14.0, 0.788, 0.033, 88.0, 5.0, 0.0025, 14.0,
                        0.033, 14.0, 300.0, 1000.0, 2.5e-7, False, 0.076, 0.002, 0.0, 0.0, 0.0,
                        1e-3, 6.35e-4)


def warm_up() -> None:
    """Compile (or load from the cache) the batch kernels with a two-sample run."""
    two = (np.array([0.0, 1e-3]), np.array([1e-3, 1e-3]))
    lengths, rotations, positions = np.array([0.05, 0.05]), np.array([0.0, 1e-3]), two[1] * 1e-3
    model = [MODEL_III_B, 1203.0, 374.0, 14.0, 0.788, 0.033, 88.0, 5.0, 0.0025, 14.0, 0.033, 14.0]
    KERNEL(*two, lengths, rotations, np.zeros(6), np.array([*model, 6.35e-4, 0.0]),
           np.empty((2, 5)), np.empty(2, np.int8))
    tissue = np.array([[*model, 300.0, 1000.0, 2.5e-7, 1.0, 0.076, 0.002, 6.35e-4]])
    KERNEL_DISPLACEMENT(*two, positions, lengths, rotations, np.zeros(10), tissue[0],
                        np.empty((2, 6)), np.empty(2, np.int8))
    BANK_DISPLACEMENT(*two, positions, lengths, rotations, np.zeros((1, 10)), tissue,
                      np.empty((1, 2, 6)), np.empty((1, 2), np.int8))
    load_sample_displacement()
