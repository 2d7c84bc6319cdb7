"""Tissue physics: distributed LuGre friction, tissue motion, SLS puncture, layers, cutting.

The ground truth is deliberately richer than the estimators' lumped models (math.md):

* **Distributed friction** (002 eq. 1 and 3). The tissue along the needle path ``[0, T]`` is cut
  into ``elements`` material elements fixed to the tissue; the shaft slides past them. Each
  element in contact carries its own LuGre bristle state ``z_i``:
  ``dz_i/dt = v_rel - sigma0 |v_rel| / g(v_rel) z_i`` and
  ``dF_i = w_i (sigma0 z_i + sigma1 dz_i/dt + sigma2 v_rel)``, where ``w_i`` is the normal load
  carried by the element (load intensity ``f_n(zeta)`` times covered length). There is no
  separation ``z = psi(zeta) phi(t)``: every element keeps its own history. An element that joins
  the contact starts with ``z = 0``; one that leaves it is reset. The bristles belong to the
  shaft surface (002's distributed model: ``z = 0`` where the shaft enters the contact), so the
  deflection field is transported with the relative velocity across the tissue-fixed grid
  (first-order upwind, inflow ``z = 0`` at the entry face while inserting, at the contact end
  while retracting); the local ``z`` update is then the exact linear one of math.md (v_rel held
  over the step). In steady sliding on a uniform load this reproduces Model I (002 eq. 9).
* **A spinning needle** (math.md, the vector LuGre bristle; 000: rotation lowers the insertion
  force). The slip at the shaft surface is ``u = (v_rel, omega r)``, axial and tangential
  (``omega`` the ``needle_rotation`` joint's velocity, ``r`` the needle's outer radius), and each
  element's bristle is a vector: ``dz_i/dt = u - sigma0 |u| / g(|u|) z_i``,
  ``dF_i = w_i (sigma0 z_i + sigma1 dz_i/dt + sigma2 u)``. In steady sliding the axial friction
  is ``g(|u|) v_rel / |u|`` per unit load, so it falls as ``omega r`` grows beside ``v_rel``; the
  tangential friction times ``r`` is the friction torque about the needle axis. Both bristle
  components travel with the shaft axially (the transport above). The tissue bodies move
  along the needle axis only: the axial friction drags them, the tangential one does not (the
  tissue's twist about the needle is not modelled). The tip's cutting and the punctures do not
  depend on the spin (no model of that effect is cited). With ``omega = 0`` the update is
  exactly the 1-D one.
* **Normal-load profile** along the contact patch ``[0, L]`` (entry face to tip, or to the exit
  face when the needle passes through a slab): isosceles trapezoid (III-B, default), right
  trapezoid (III-A, ramp at the entry face) or uniform, with ramp width ``w``. The plateau
  intensity is ``1 / (L_id - w)`` (isosceles), ``1 / (L_id - w/2)`` (right) or ``1 / L_id``
  (uniform) so that the load is 1 (unit load) at the reference contact length ``L_id``, the
  convention of 002's identification (math.md, Model III).
* **Tissue motion** (001). The tissue along the path is split into ``bodies`` segments, each a
  mass-spring-damper to ground dragged by the friction of its own elements (and, for the body at
  the tip, by the tip force), so the relative velocity lags the needle velocity. Each body is
  solved *implicitly* every step (math.md, numerical trap): backward Euler on the body with the
  friction evaluated through the exact bristle update at the trial relative velocity; because all
  elements of one (body, layer) group share ``v_rel``, the group friction is an O(1) function of
  ``sum w_i`` and ``sum w_i z_i``, and the root is found by a bracketed Illinois iteration.
* **Puncture** (004 eq. 1): before a layer boundary (the surface is the first) ruptures, the
  tip deflects it and the deformation force follows the standard linear solid
  ``F + (eta/mu1) dF/dt = mu2 x + eta (1 + mu2/mu1) dx/dt`` (exact update for piecewise-linear
  x). It ruptures when the force reaches the layer's puncture force; internal boundaries give
  the internal puncture events of 003 Fig. 16 / 004's second puncture at 82 mm.
* **Cutting** (004 eq. 31) while the tip advances into uncut tissue (beyond the deepest point cut
  so far, ``max_depth``); none while it slides along the existing track.
* **Relaxation** after a stop at the crack front: the tip-zone force relaxes as the same SLS
  under held displacement, ``F(t) = F0 (rho + (1 - rho) exp(-t mu1/eta))`` with
  ``rho = mu2/(mu1 + mu2)`` (the shape of 003 eq. 2-4, ``y = A exp(-b t) + C``); the tissue
  bodies add their own slower creep of the friction.
* **Compression ahead of a slow crack** (003 Table 4, sec. 4.5; off unless
  ``slow_crack_compression`` > 0): a slow crack does not run smoothly; the tip presses the
  tissue ahead beyond the cutting force before it gives way (003's rupture force is higher at
  1.016 mm/s than at 12.7 and 25.4 mm/s, its internal punctures more frequent). The mean extra
  force ``q`` tends to ``Q exp(-v_crack / v_c)`` over a crack advance ``l``
  (``dq = (Q exp(-v/v_c) - q) da / l``), is held while the needle advances, relaxes as a
  Maxwell element (``q exp(-t / tau)``) while it is held and is let go with the tip zone. So
  only a slow insertion ends with much compression to relax (003 eq. 2-4: a = 0.38 N at
  1.016 mm/s, 0.19-0.21 N faster). It is part of the truth's puncture (deformation) force.

All quantities SI. The numba kernels here are called by :mod:`needle_robot_sim.simulator`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit
from scipy import integrate, special

#: Columns of the per-layer parameter table (one row per layer): TissueConfig's per-layer
#: fields of the same names (DEPTH: ``layer_depths``), :meth:`TissueConfig.layer_table`.
Layer = IntEnum('Layer', (
    'DEPTH SIGMA0 SIGMA1 SIGMA2 MU_S MU_C ALPHA LOAD_SCALE PUNCTURE_FORCE MU1 MU2 ETA '
    'CUTTING_ET CUTTING_ER CUTTING_B1 CUTTING_B2 CUTTING_B3'), start=0)

#: Normal-load profile kinds.
LOAD_UNIFORM, LOAD_RIGHT, LOAD_ISOSCELES = 0, 1, 2
LOAD_PROFILES = {'uniform': LOAD_UNIFORM, 'right': LOAD_RIGHT, 'isosceles': LOAD_ISOSCELES}
#: ``tissue.friction_truth``: the distributed elements (default), or the estimators' own lumped
#: Model III-B (002 eq. 17-19) as the truth, so that identification can be checked to recover
#: known parameters (the identification tests).
FRICTION_TRUTHS = ('distributed', 'lumped_iii_b')
#: Columns of the (body, layer) group table, one row per group of elements sharing the slip:
#: ``W = sum w_i``, ``S = sum w_i z_i`` (axial), the exact update ``z_i <- A + e z_i`` of the
#: step (A [m], e [-], from :func:`group_friction`), ``sum w_i z_i`` before the transport of z;
#: then the tangential bristle's ``S``, its ``S`` before the transport and its ``A`` [m].
Group = IntEnum('Group', (
    'LOAD BRISTLE_LOAD UPDATE_OFFSET UPDATE_DECAY BRISTLE_LOAD_BEFORE '
    'TANGENTIAL_BRISTLE_LOAD TANGENTIAL_BRISTLE_LOAD_BEFORE TANGENTIAL_UPDATE_OFFSET'), start=0)


# ----------------------------------------------------------------------------- closed forms
def stribeck(v: float | np.ndarray, mu_s: float, mu_c: float, alpha: float) -> np.ndarray:
    """Stribeck curve ``g(v) = mu_c + (mu_s - mu_c) exp(-alpha |v|)`` (002 eq. 2, gamma = 1)."""
    return mu_c + (mu_s - mu_c) * np.exp(-alpha * np.abs(v))


def model_i_friction(
    v: float | np.ndarray,
    *,
    normal_load: float,
    contact_length: float,
    sigma0: float,
    sigma2: float,
    mu_s: float,
    mu_c: float,
    alpha: float,
) -> np.ndarray:
    """Model I: steady sliding friction on a uniform load (002 eq. 9, math.md) [N].

    ``F = F_n (sign(v) g [1 - g/(sigma0 L) (1 - exp(-sigma0 L / g))] + sigma2 v)``.
    """
    g = stribeck(v, mu_s, mu_c, alpha)
    s0l = sigma0 * contact_length
    return normal_load * (
        np.sign(v) * g * (1.0 - g / s0l * (1.0 - np.exp(-s0l / g))) + sigma2 * np.asarray(v)
    )


def cutting_force(
    crack_depth: float | np.ndarray,
    *,
    bevel_angle: float,
    outer_diameter: float,
    e_t: float,
    e_r: float,
    b1: float,
    b2: float,
    b3: float,
) -> np.ndarray:
    """Tip cutting force of 004 eq. 31 [N].

    ``F_c = tan(a_b/2)/E_T (2 tan(a_b/2)^2 exp(-b1 (a - b2)) / (3 b3 w_c) - 1/(2 E_R))^-2``.
    The extracted text (and math.md) print ``exp(+b1 (a - b2))``; that form does not tend to the
    deep limit eq. 32 the paper derives from it (it tends to 0), so the decaying exponential is
    used. With 004 Table II values both forms agree within 0.3 % up to a = 100 mm.

    Args:
        crack_depth: crack length a [m] (tip depth beyond the layer's entry boundary).
        bevel_angle: bevel angle alpha_b [rad].
        outer_diameter: needle outer diameter w_c [m].
        e_t: tissue stiffness at the crack surface E_T [N/m^2].
        e_r: tissue stiffness E_R [N/m] (004: E_R = mu2).
        b1: R-curve rate [1/m].
        b2: R-curve offset [m].
        b3: b0*b1 [N/m^2].

    """
    t = math.tan(0.5 * bevel_angle)
    a = np.asarray(crack_depth, dtype=float)
    inner = 2.0 * t * t * np.exp(-b1 * (a - b2)) / (3.0 * b3 * outer_diameter) - 0.5 / e_r
    return t / e_t / inner**2


def cutting_force_deep_limit(*, bevel_angle: float, e_t: float, e_r: float) -> float:
    """Deep-crack cutting force, 004 eq. 32: ``4 tan(alpha_b/2) E_R^2 / E_T`` [N]."""
    return 4.0 * math.tan(0.5 * bevel_angle) * e_r**2 / e_t


def sls_force_constant_velocity(
    t: float | np.ndarray, *, velocity: float, mu1: float, mu2: float, eta: float
) -> np.ndarray:
    """SLS force (004 eq. 1) for ``x = velocity * t`` from rest, ``F(0) = 0`` [N].

    ``F = K v + mu2 v (t - tau) + (mu2 v tau - K v) exp(-t/tau)``, ``tau = eta/mu1``,
    ``K = eta (1 + mu2/mu1)``.
    """
    tau = eta / mu1
    k = eta * (1.0 + mu2 / mu1)
    tt = np.asarray(t, dtype=float)
    return k * velocity + mu2 * velocity * (tt - tau) + (mu2 * velocity * tau - k * velocity) * (
        np.exp(-tt / tau)
    )


def sls_relaxation(t: float | np.ndarray, *, initial_force: float, mu1: float, mu2: float,
                   eta: float) -> np.ndarray:
    """SLS force relaxation under held displacement (003 eq. 2-4 shape) [N].

    ``F(t) = F0 (rho + (1 - rho) exp(-t mu1/eta))``, ``rho = mu2/(mu1 + mu2)``: that is
    ``A exp(-b t) + C`` with ``b = mu1/eta``, ``C = rho F0``, ``A = (1 - rho) F0``.
    """
    rho = mu2 / (mu1 + mu2)
    return initial_force * (rho + (1.0 - rho) * np.exp(-np.asarray(t, dtype=float) * mu1 / eta))


def modulated_mean_friction(
    v0: float,
    amplitude: float,
    omega: float,
    *,
    normal_load: float,
    mu_s: float,
    mu_c: float,
    alpha: float,
    sigma2: float,
) -> float:
    """Mean quasi-static LuGre friction over a period of ``v = v0 + a w cos(w t)`` (000) [N].

    Numerical average of ``F_n (sign(v) g(v) + sigma2 v)`` (000 eq. 6-11 with the quasi-static
    state of eq. 5). For ``v0 > a w`` it equals math.md's closed form
    ``F_n [mu_c + (mu_s - mu_c) exp(-alpha |v0|) I0(alpha a w)] sign(v0) + F_n sigma2 v0``
    (:func:`modulated_mean_friction_closed_form`).
    """
    aw = amplitude * omega

    def integrand(phase: float) -> float:
        v = v0 + aw * math.cos(phase)
        g = mu_c + (mu_s - mu_c) * math.exp(-alpha * abs(v))
        return math.copysign(g, v) if v != 0.0 else 0.0

    if abs(v0) < aw:  # split at the sign changes for an accurate quadrature
        p = math.acos(-v0 / aw)
        parts = [(0.0, p), (p, 2.0 * math.pi - p), (2.0 * math.pi - p, 2.0 * math.pi)]
    else:
        parts = [(0.0, 2.0 * math.pi)]
    total = sum(integrate.quad(integrand, lo, hi, limit=200)[0] for lo, hi in parts)
    return normal_load * (total / (2.0 * math.pi) + sigma2 * v0)


def modulated_mean_friction_closed_form(
    v0: float, amplitude: float, omega: float, *, normal_load: float, mu_s: float, mu_c: float,
    alpha: float, sigma2: float,
) -> float:
    """Return the two closed-form limits of 000 (math.md) [N].

    ``v0 > a w``:
    ``F_n [mu_c + (mu_s-mu_c) exp(-alpha|v0|) I0(alpha a w)] sign(v0) + F_n sigma2 v0``;
    ``a w >> v0``: ``F_n (2 mu_c / (pi a w) + sigma2) v0``.
    """
    aw = amplitude * omega
    if abs(v0) > aw:
        return normal_load * (
            (mu_c + (mu_s - mu_c) * math.exp(-alpha * abs(v0)) * special.i0(alpha * aw))
            * math.copysign(1.0, v0) + sigma2 * v0
        )
    return normal_load * (2.0 * mu_c / (math.pi * aw) + sigma2) * v0


def normal_load_of_length(length: float, *, ramp_width: float, kind: int, plateau: float) -> float:
    """Total normal load ``F_n(L)`` of the analytic profile (math.md, III-A / III-B) [-]."""
    w = ramp_width
    if kind == LOAD_UNIFORM:
        return plateau * length
    if kind == LOAD_RIGHT:
        return plateau * (length**2 / (2 * w) if length <= w else length - 0.5 * w)
    return plateau * (length**2 / (4 * w) if length <= 2 * w else length - w)


def plateau_intensity(reference_length: float, ramp_width: float, kind: int) -> float:
    """Plateau intensity f [1/m] giving ``F_n(L_id) = 1`` (math.md, Model III)."""
    unit = normal_load_of_length(reference_length, ramp_width=ramp_width, kind=kind, plateau=1.0)
    return 1.0 / unit


# ----------------------------------------------------------------------------- numba kernels
@njit(cache=True)
def load_intensity(zeta: float, length: float, ramp: float, kind: int, plateau: float) -> float:
    """Normal-load intensity ``f_n(zeta)`` [1/m] on the contact patch ``[0, length]``."""
    if zeta <= 0.0 or zeta >= length:
        return 0.0
    if kind == LOAD_UNIFORM:
        return plateau
    if kind == LOAD_RIGHT:  # ramp at the entry face
        return plateau * min(1.0, zeta / ramp)
    # isosceles: ramps of width w at both ends (a triangle while L <= 2w)
    return plateau * min(1.0, zeta / ramp, (length - zeta) / ramp)


@njit(cache=True)
def group_friction(
    v: float, vt: float, w_sum: float, wz_sum: float, wz_prev: float, wzt_sum: float,
    wzt_prev: float, lp: np.ndarray, layer: int, dt: float,
) -> tuple[float, float, float, float, float]:
    """Friction of a group of elements sharing the slip, with the exact bristle update.

    The slip at the shaft surface is ``u = (v, vt)``: axial ``v = v_rel`` and tangential
    ``vt = omega r`` (needle spin rate times radius). The bristle is the vector LuGre state
    (math.md, a spinning needle): ``dz/dt = u - sigma0 |u| / g(|u|) z``. For a held ``u`` the
    element update is ``z_i <- A + e z_i`` per component (``A = u (1 - e) / c``,
    ``e = exp(-c dt)``, ``c = sigma0 |u| / g(|u|)``), so the group's force
    ``sum w_i (sigma0 z_i' + sigma1 (z_i' - z_i)/dt + sigma2 u)`` only needs ``W = sum w_i`` and
    ``S = sum w_i z_i`` per component (002 eq. 3). ``dz/dt`` is the local rate at the tissue
    point, so it includes the transport of z with the shaft: ``wz_prev`` and ``wzt_prev`` are
    ``sum w_i z_i`` before the transport step. With ``vt == 0`` this is exactly the 1-D update
    (``|u| = |v|``; the tangential outputs are then 0 when the tangential sums are).

    Returns:
        (axial force [N], tangential force [N], axial A [m], tangential A [m], e [-]).

    """
    s0 = lp[layer, Layer.SIGMA0]
    s1 = lp[layer, Layer.SIGMA1]
    s2 = lp[layer, Layer.SIGMA2]
    av = abs(v) if vt == 0.0 else math.hypot(v, vt)
    g = lp[layer, Layer.MU_C] + (lp[layer, Layer.MU_S] - lp[layer, Layer.MU_C]) * math.exp(
        -lp[layer, Layer.ALPHA] * av
    )
    c = s0 * av / g
    cdt = c * dt
    if cdt < 1e-12:
        e = 1.0 - cdt
        a = v * dt
        at = vt * dt
    else:
        e = math.exp(-cdt)
        a = v * (-math.expm1(-cdt)) / c
        at = vt * (-math.expm1(-cdt)) / c
    force = (s0 + s1 / dt) * (a * w_sum + e * wz_sum) - (s1 / dt) * wz_prev + s2 * v * w_sum
    force_t = ((s0 + s1 / dt) * (at * w_sum + e * wzt_sum) - (s1 / dt) * wzt_prev
               + s2 * vt * w_sum)
    return force, force_t, a, at, e


@njit(cache=True)
def body_residual(
    u: float, v: float, vt: float, x_old: float, u_old: float, m: float, k: float, c: float,
    f_ext: float, body: int, n_layers: int, groups: np.ndarray, lp: np.ndarray, dt: float,
) -> float:
    """Backward-Euler residual of one tissue body at trial velocity ``u`` [N].

    ``m (u - u_old)/dt + k (x_old + u dt) + c u - F_f(v - u, vt) - f_ext``: the axial friction
    of the slip ``(v - u, vt)`` drags the body; the tangential friction does not (the tissue
    moves along the needle axis only).
    """
    r = m * (u - u_old) / dt + k * (x_old + u * dt) + c * u - f_ext
    for layer in range(n_layers):
        g = body * n_layers + layer
        if groups[g, Group.LOAD] > 0.0:
            f, _, _, _, _ = group_friction(
                v - u, vt, groups[g, Group.LOAD], groups[g, Group.BRISTLE_LOAD],
                groups[g, Group.BRISTLE_LOAD_BEFORE], groups[g, Group.TANGENTIAL_BRISTLE_LOAD],
                groups[g, Group.TANGENTIAL_BRISTLE_LOAD_BEFORE], lp, layer, dt)
            r -= f
    return r


@njit(cache=True)
def solve_body(
    v: float, vt: float, x_old: float, u_old: float, m: float, k: float, c: float, f_ext: float,
    body: int, n_layers: int, groups: np.ndarray, lp: np.ndarray, dt: float,
) -> float:
    """Tissue-body velocity at the end of the step (implicit, bracketed Illinois iteration).

    Backward Euler on the body with the friction through the exact bristle update. The residual
    is increasing in ``u`` except where the Stribeck drop, amplified by ``sigma1 dz/dt``, exceeds
    ``m/dt + c`` (math.md, numerical trap); there several roots exist and the one nearest the
    previous velocity (continuity) is taken: the bracket grows outward from ``u_old``. ``vt``
    is the tangential slip (spin rate times needle radius) [m/s], held.
    """
    r0 = body_residual(u_old, v, vt, x_old, u_old, m, k, c, f_ext, body, n_layers, groups, lp, dt)
    if r0 == 0.0:
        return u_old
    direction = 1.0 if r0 < 0.0 else -1.0
    step = 1e-6 + 1e-3 * abs(v - u_old)
    near, r_near = u_old, r0
    far = u_old + direction * step
    r_far = body_residual(far, v, vt, x_old, u_old, m, k, c, f_ext, body, n_layers, groups, lp, dt)
    it = 0
    while (r_far < 0.0) == (r0 < 0.0) and r_far != 0.0 and it < 80:
        near, r_near = far, r_far
        step *= 2.0
        far = u_old + direction * step
        r_far = body_residual(far, v, vt, x_old, u_old, m, k, c, f_ext, body, n_layers, groups, lp,
                              dt)
        it += 1
    if r_far == 0.0:
        return far
    if near < far:
        lo, r_lo, hi, r_hi = near, r_near, far, r_far
    else:
        lo, r_lo, hi, r_hi = far, r_far, near, r_near
    side = 0
    u = 0.5 * (lo + hi)
    for _ in range(100):
        if r_hi == r_lo:
            u = 0.5 * (lo + hi)
        else:
            u = hi - r_hi * (hi - lo) / (r_hi - r_lo)  # regula falsi
            if not (lo < u < hi):
                u = 0.5 * (lo + hi)
        r = body_residual(u, v, vt, x_old, u_old, m, k, c, f_ext, body, n_layers, groups, lp, dt)
        if r == 0.0 or hi - lo < 1e-12:
            break
        if r > 0.0:
            hi, r_hi = u, r
            if side == 1:
                r_lo *= 0.5  # Illinois modification
            side = 1
        else:
            lo, r_lo = u, r
            if side == -1:
                r_hi *= 0.5
            side = -1
        if abs(r) < 1e-11:
            break
    return u


@njit(cache=True)
def lumped_iii_b_step(z: float, zt: float, v: float, vt: float, dt: float, length: float,
                      lp: np.ndarray, lam: float, ramp: float, plateau: float
                      ) -> tuple[float, float, float, float]:
    """One step of the lumped Model III-B (002 eq. 17-19, math.md) as the friction truth.

    ``dz/dt = u - sigma0 |u|/g(|u|) z + beta2(L) v z`` for the slip ``u = (v, vt)`` (axial,
    tangential) and the vector bristle ``z = (z, zt)``, with the exact update for u held over
    dt; ``F = F_n(L) (sigma0 z + sigma1 dz/dt + sigma2 u)`` per component,
    ``F_n = f L^2/(4w)`` (L <= 2w) or ``f (L - w)``; ``|z| <= mu_s/sigma0`` (at that bound, moving
    outward, ``dz/dt`` is taken 0). Parameters of layer 0. With ``vt == zt == 0`` it is exactly
    the 1-D model. Returns (z, zt, axial force [N], tangential force [N]).
    """
    if length <= 1e-6:
        return 0.0, 0.0, 0.0, 0.0
    s0 = lp[0, Layer.SIGMA0]
    mu_s = lp[0, Layer.MU_S]
    mu_c = lp[0, Layer.MU_C]
    av = abs(v) if vt == 0.0 else math.hypot(v, vt)
    g = mu_c + (mu_s - mu_c) * math.exp(-lp[0, Layer.ALPHA] * av)
    if length <= 2.0 * ramp:
        beta = -2.0 * (lam + 2.0) * (2.0**lam - 1.0) / ((2.0 ** (lam + 1.0) - 1.0) * length)
        load = plateau * length * length / (4.0 * ramp)
    else:
        a = length - ramp
        beta = -(lam + 2.0) * (a ** (lam + 1.0) + ramp ** (lam + 1.0) - length ** (lam + 1.0)) / (
            a ** (lam + 2.0) + ramp ** (lam + 2.0) - length ** (lam + 2.0))
        load = plateau * (length - ramp)
    c = s0 * av / g - beta * v
    x = max(c * dt, -50.0)
    if x == 0.0:
        z_new = z + v * dt
        zt_new = zt + vt * dt
    else:
        z_new = z * math.exp(-x) - v * dt * math.expm1(-x) / x
        zt_new = zt * math.exp(-x) - vt * dt * math.expm1(-x) / x
    z_max = mu_s / s0
    if zt_new == 0.0:
        z_new = min(max(z_new, -z_max), z_max)
        mag = abs(z_new)
    else:
        mag = math.hypot(z_new, zt_new)
        if mag > z_max:
            z_new *= z_max / mag
            zt_new *= z_max / mag
            mag = z_max
    z_dot = v - c * z_new
    zt_dot = vt - c * zt_new
    if mag >= z_max and z_dot * z_new + zt_dot * zt_new > 0.0:
        z_dot = 0.0
        zt_dot = 0.0
    s1 = lp[0, Layer.SIGMA1]
    s2 = lp[0, Layer.SIGMA2]
    return (z_new, zt_new, load * (s0 * z_new + s1 * z_dot + s2 * v),
            load * (s0 * zt_new + s1 * zt_dot + s2 * vt))


@njit(cache=True)
def cutting_force_kernel(a: float, lp: np.ndarray, layer: int, tan_half: float,
                         outer_diameter: float) -> float:
    """004 eq. 31 for the layer (see :func:`cutting_force`) [N]."""
    et = lp[layer, Layer.CUTTING_ET]
    if et <= 0.0:
        return 0.0
    b1 = lp[layer, Layer.CUTTING_B1]
    b2 = lp[layer, Layer.CUTTING_B2]
    inner = 2.0 * tan_half * tan_half * math.exp(-b1 * (a - b2)) / (
        3.0 * lp[layer, Layer.CUTTING_B3] * outer_diameter
    ) - 0.5 / lp[layer, Layer.CUTTING_ER]
    return tan_half / et / (inner * inner)


@njit(cache=True)
def sls_step(force: float, x_old: float, x_new: float, mu1: float, mu2: float, eta: float,
             dt: float) -> float:
    """Exact SLS update (004 eq. 1) over one step with x linear in time [N]."""
    tau = eta / mu1
    k = eta * (1.0 + mu2 / mu1)
    xd = (x_new - x_old) / dt
    e = math.exp(-dt / tau)
    a = mu2 * x_old + k * xd
    b = mu2 * xd
    return a + b * (dt - tau) + (force - a + b * tau) * e


@dataclass(frozen=True)
class TissueConfig:
    """Tissue parameters (SI). Per-layer entries are tuples, one value per layer.

    Attributes:
        thickness: tissue extent along the needle path T [m] (slab thickness; the far face is
            an exit face: contact stops there and the tip beyond it is outside).
        surface_offset: distance from the RCM to the tissue surface along the needle [m].
        load_profile: ``'isosceles'`` (III-B), ``'right'`` (III-A) or ``'uniform'``.
        ramp_width: load ramp width w [m] (002: 2.5 mm).
        reference_length: contact length L_id with unit normal load [m] (002: 76 mm).
        bodies: number of tissue bodies along the depth (tissue motion).
        mass: total tissue mass dragged [kg] (shared by the bodies in proportion to length).
        stiffness: total tissue stiffness to ground [N/m].
        damping: total tissue damping to ground [N s/m].
        motion: False keeps the tissue rigid (relative velocity = needle velocity).
        stop_velocity: needle speed below which the needle counts as stopped [m/s]: the tip
            cuts while the needle advances faster; after a stop it presses the front until
            that force reaches the cutting force.
        tip_relaxation: relax the tip-zone force after a stop (SLS) instead of dropping it.
        friction_truth: ``'distributed'`` (the element model above) or ``'lumped_iii_b'``: the
            friction is the lumped Model III-B of layer 0's parameters with ``lumped_lambda``
            (:func:`lumped_iii_b_step`; with ``motion`` True the tissue bodies still move under
            the distributed friction, so set ``motion: false`` for an exact lumped truth).
        lumped_lambda: lambda of the lumped truth [-], in [0.5, 5].
        slow_crack_compression: compression force of the tissue ahead of a crack that barely
            moves [N]: a slow crack presses the tissue beyond the cutting force before it gives
            way (003 Table 4, sec. 4.5); at crack speed v it tends to this times
            ``exp(-v / slow_crack_speed)`` and relaxes once the crack stops (0: none).
        slow_crack_speed: crack speed over which that compression falls by 1/e [m/s].
        slow_crack_length: crack advance over which the compression builds up [m].
        slow_crack_relaxation_time: relaxation time of that compression once the crack stops
            [s].
        layer_depths: start depth of each layer [m]; the first is 0 (the surface).
        sigma0: bristle stiffness per unit load [N/m].
        sigma1: bristle damping per unit load [N s/m].
        sigma2: viscous friction per unit load [N s/m].
        mu_s: stiction level per unit load [N].
        mu_c: Coulomb level per unit load [N].
        alpha: Stribeck rate [s/m].
        load_scale: normal-load multiplier of the layer [-].
        puncture_force: force at which the layer's entry boundary ruptures [N].
        mu1, mu2, eta: SLS parameters of the layer (004 eq. 1) [N/m, N/m, N s/m].
        cutting_et: E_T [N/m^2] (0 disables cutting in the layer).
        cutting_er: E_R [N/m] (004: E_R = mu2).
        cutting_b1: R-curve b1 [1/m].
        cutting_b2: R-curve b2 [m].
        cutting_b3: R-curve b3 = b0 b1 [N/m^2].

    """

    thickness: float = 0.12
    surface_offset: float = 0.0
    load_profile: str = 'isosceles'
    ramp_width: float = 2.5e-3
    reference_length: float = 0.076
    bodies: int = 2
    mass: float = 0.05
    stiffness: float = 200.0
    damping: float = 80.0
    motion: bool = True
    stop_velocity: float = 1.0e-4
    tip_relaxation: bool = True
    friction_truth: str = 'distributed'
    lumped_lambda: float = 5.0
    slow_crack_compression: float = 0.0
    slow_crack_speed: float = 0.004
    slow_crack_length: float = 0.01
    slow_crack_relaxation_time: float = 0.5
    layer_depths: tuple[float, ...] = (0.0,)
    sigma0: tuple[float, ...] = (1203.0,)
    sigma1: tuple[float, ...] = (374.0,)
    sigma2: tuple[float, ...] = (14.0,)
    mu_s: tuple[float, ...] = (0.788,)
    mu_c: tuple[float, ...] = (0.033,)
    alpha: tuple[float, ...] = (88.0,)
    load_scale: tuple[float, ...] = (1.0,)
    puncture_force: tuple[float, ...] = (1.284,)
    mu1: tuple[float, ...] = (34.3,)
    mu2: tuple[float, ...] = (55.7,)
    eta: tuple[float, ...] = (66.5,)
    cutting_et: tuple[float, ...] = (2400.0,)
    cutting_er: tuple[float, ...] = (55.7,)
    cutting_b1: tuple[float, ...] = (70.0,)
    cutting_b2: tuple[float, ...] = (5.1e-3,)
    cutting_b3: tuple[float, ...] = (5.0e8,)

    @property
    def n_layers(self) -> int:
        """Number of layers."""
        return len(self.layer_depths)

    def layer_table(self) -> np.ndarray:
        """Per-layer parameter table (rows layers, columns :data:`Layer`)."""
        cols = [getattr(self, 'layer_depths' if c is Layer.DEPTH else c.name.lower())
                for c in Layer]
        return np.ascontiguousarray(np.array(cols, dtype=float).T)
