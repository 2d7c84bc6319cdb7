"""The simulator's numba kernel: the whole step, servos, tissue, F/T sensor and outputs.

:func:`run_block` advances the simulation by a block of steps without allocating, on the flat
arrays :func:`sim_arrays.build_arrays` lays out (their layouts, ``IntEnum`` members numba reads
as compile-time integer constants, are :mod:`sim_arrays`'). The kernel is cached
(``cache=True``: a second process compiles nothing).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from needle_robot_sim import robot as rb
from needle_robot_sim import tissue as ts
from needle_robot_sim.kinematics import INSERTION, ROTATION, tip_pose_into
from needle_robot_sim.sim_arrays import (
    Body,
    Element,
    ElementIndex,
    Out,
    Param,
    State,
)
from needle_robot_sim.tissue import Group

__all__ = ['material_point', 'run_block']


# ----------------------------------------------------------------------------- kernel
@njit(cache=True)
def material_point(d: float, bodies: np.ndarray, nb: int) -> tuple[float, int, float]:
    """The material coordinate y [m] at fixed-frame depth ``d``: ``y + x_t(y) = d``.

    The tissue displacement ``x_t`` is the bodies' positions at their centres, linear between
    them and constant beyond the first and last (one continuous tissue; the map is monotone
    while no segment is compressed to nothing). Returns ``(y, b, share)``: y lies between the
    centres of bodies b and b + 1 at ``share`` (0 at b's centre; 0 beyond the end centres).
    """
    if nb == 1 or d - bodies[Body.POSITION, 0] <= bodies[Body.CENTRE, 0]:
        return d - bodies[Body.POSITION, 0], 0, 0.0
    for b in range(nb - 1):
        ca = bodies[Body.CENTRE, b]
        cb = bodies[Body.CENTRE, b + 1]
        xa = bodies[Body.POSITION, b]
        xb = bodies[Body.POSITION, b + 1]
        if d - xb <= cb:
            slope = (xb - xa) / (cb - ca)
            y = (d - xa + ca * slope) / (1.0 + slope)
            return y, b, (y - ca) / (cb - ca)
    return d - bodies[Body.POSITION, nb - 1], nb - 1, 0.0


@njit(cache=True)
def run_block(
    k0: int, n: int, s: np.ndarray, joints: np.ndarray, servo: np.ndarray, elem: np.ndarray,
    elem_idx: np.ndarray, bodies: np.ndarray, groups: np.ndarray, lp: np.ndarray,
    p: np.ndarray, cmd: np.ndarray, noise: np.ndarray, ring: np.ndarray, work: np.ndarray,
    scratch: np.ndarray, out: np.ndarray, rec: np.ndarray,
) -> None:
    """Advance ``n`` steps from step ``k0`` (arrays in :class:`KernelArrays` order).

    ``noise`` must hold the draws of the noise block of steps ``k0 .. k0 + n - 1`` (a block
    never spans two). After each step ``out`` holds its outputs and, when ``rec`` has rows,
    ``rec[i]`` a copy of them (``rec`` of shape (n, len(Out)), or (0, len(Out)) for none).
    """
    dt = p[Param.DT]
    n_cmd = cmd.shape[0]
    cmd_ring = p[Param.COMMAND_RING] > 0.0
    nl = int(p[Param.LAYERS])
    nb = int(p[Param.BODIES])
    ne = int(p[Param.ELEMENTS])
    h = p[Param.ELEMENT_LENGTH]
    thick = p[Param.THICKNESS]
    vstop = p[Param.STOP_VELOCITY]
    m_needle = p[Param.NEEDLE_MASS]
    acc = scratch[0:5]
    ext = scratch[5:10]
    true_w = scratch[10:16]
    rcm = p[Param.RCM_X:Param.RCM_Z + 1]
    for i in range(n):
        k = k0 + i
        if cmd_ring:
            kc = k % n_cmd
            kn = (k + 1) % n_cmd
        else:
            kc = min(k, n_cmd - 1)
            kn = min(k + 1, n_cmd - 1)
        for j in range(5):
            acc[j] = (cmd[kn, 5 + j] - cmd[kc, 5 + j]) / dt
            ext[j] = 0.0
        ext[INSERTION] = s[State.INTERACTION_FORCE]
        ext[ROTATION] = s[State.FRICTION_TORQUE]
        rb.servo_step(joints, servo, cmd[kc, 0:5], cmd[kc, 5:10], acc, ext,
                      p[Param.DERIVATIVE_ALPHA], dt)
        v = joints[rb.ServoState.VELOCITY, INSERTION]
        # the spin's slip at the shaft surface (the tissue does not turn with the needle)
        spin = joints[rb.ServoState.VELOCITY, ROTATION]
        vt = spin * p[Param.NEEDLE_RADIUS]
        a_needle = joints[rb.ServoState.ACCELERATION, INSERTION]
        d = joints[rb.ServoState.POSITION, INSERTION] - p[Param.SURFACE_OFFSET]

        # ---- tip position in tissue material coordinates: the material point at the tip of
        # the one continuous displacement field (linear between the bodies' centres), so the
        # tip's material depth moves with the needle and the tissue, never jumps
        dm, tb, share = material_point(d, bodies, nb)
        tb_next = min(tb + 1, nb - 1)
        x_tip = (1.0 - share) * bodies[Body.POSITION, tb] + share * bodies[Body.POSITION, tb_next]

        # ---- boundary deformation and rupture (SLS, 004 eq. 1)
        nextb = int(s[State.NEXT_BOUNDARY])
        event = 0.0
        deforming = False
        b_next = lp[nextb, ts.Layer.DEPTH] if nextb < nl else 1e9
        if nextb < nl and dm > b_next:
            if s[State.BOUNDARY_DEFLECTION] == 0.0 and s[State.TIP_ZONE_LOADED] > 0.0:
                # the cutting tip meets the layer: the tip's load passes to the layer's
                # deflection (continuous force), as if it had been pressed by that much
                s[State.BOUNDARY_OFFSET] = s[State.TIP_ZONE_FORCE] / (
                    lp[nextb, ts.Layer.MU1] + lp[nextb, ts.Layer.MU2])
                s[State.BOUNDARY_FORCE] = s[State.TIP_ZONE_FORCE]
                s[State.BOUNDARY_DEFLECTION] = s[State.BOUNDARY_OFFSET]
                s[State.TIP_ZONE_FORCE] = 0.0
                s[State.TIP_ZONE_LOADED] = 0.0
            x_new = dm - b_next + s[State.BOUNDARY_OFFSET]
            f = ts.sls_step(s[State.BOUNDARY_FORCE], s[State.BOUNDARY_DEFLECTION], x_new,
                            lp[nextb, ts.Layer.MU1], lp[nextb, ts.Layer.MU2],
                            lp[nextb, ts.Layer.ETA], dt)
            s[State.BOUNDARY_FORCE] = max(f, 0.0)
            s[State.BOUNDARY_DEFLECTION] = x_new
            deforming = True
            if s[State.BOUNDARY_FORCE] >= lp[nextb, ts.Layer.PUNCTURE_FORCE]:
                nextb += 1
                s[State.NEXT_BOUNDARY] = nextb
                s[State.BOUNDARY_FORCE] = 0.0
                s[State.BOUNDARY_DEFLECTION] = 0.0
                s[State.BOUNDARY_OFFSET] = 0.0
                s[State.MAX_DEPTH] = max(s[State.MAX_DEPTH], dm)
                s[State.PUNCTURE_COUNT] += 1.0
                event = 1.0
                deforming = False
                b_next = lp[nextb, ts.Layer.DEPTH] if nextb < nl else 1e9
        else:
            s[State.BOUNDARY_FORCE] = 0.0
            s[State.BOUNDARY_DEFLECTION] = 0.0
            s[State.BOUNDARY_OFFSET] = 0.0
        contact_end = min(dm, b_next, thick)
        if contact_end < 0.0:
            contact_end = 0.0
        in_tissue = nextb >= 1 and dm > 0.0 and dm < thick
        pos = min(max(contact_end, 0.0), thick)
        tip_layer = 0
        for lyr in range(nl):
            if lp[lyr, ts.Layer.DEPTH] <= pos:
                tip_layer = lyr

        # ---- cutting at the crack front (004 eq. 31) and the tip zone (SLS, 004 eq. 1)
        # The tip zone is an SLS whose deflection follows the material at the tip: base (its
        # deflection when the tip last cut) plus how far the tip is beyond the cut now. While
        # the needle advances the tip cuts wherever it is beyond the cut; once it has stopped
        # with the zone loaded it presses the front (the force relaxes while it is still) and
        # cuts again only when the needle advances and that force reaches the cutting force;
        # withdrawing the needle lets go of the front (and cuts nothing, even where the tissue
        # dragged back with it brings uncut material to the tip).
        f_cut = 0.0
        mu1 = lp[tip_layer, ts.Layer.MU1]
        mu2 = lp[tip_layer, ts.Layer.MU2]
        loaded = s[State.TIP_ZONE_LOADED] > 0.0 and p[Param.TIP_RELAXATION] > 0.0
        zone = in_tissue and not deforming
        x_new = s[State.TIP_ZONE_BASE] + dm - s[State.MAX_DEPTH]
        f_zone = 0.0
        if zone and loaded and (v >= -vstop or dm > s[State.MAX_DEPTH]) and x_new > 0.0:
            f_zone = max(ts.sls_step(s[State.TIP_ZONE_FORCE], s[State.TIP_ZONE_DEFLECTION],
                                     x_new, mu1, mu2, lp[tip_layer, ts.Layer.ETA], dt), 0.0)
        moving = v > vstop
        if loaded and not moving:
            s[State.TIP_ZONE_HELD] = 1.0
        cut_before = s[State.MAX_DEPTH]
        if zone and (dm > s[State.MAX_DEPTH] or event > 0.0):  # a rupture cuts on at once
            f_front = ts.cutting_force_kernel(dm - lp[tip_layer, ts.Layer.DEPTH], lp,
                                              tip_layer, p[Param.TAN_HALF_BEVEL],
                                              p[Param.OUTER_DIAMETER])
            if (v >= -vstop and not loaded) or (
                    moving and (s[State.TIP_ZONE_HELD] == 0.0 or f_zone >= f_front)):
                # into uncut tissue: cutting (after a stop, once the pressed front gives way)
                s[State.TIP_ZONE_HELD] = 0.0
                f_cut = f_front
                x_cut = f_cut / (mu1 + mu2)  # the SLS's instantaneous stiffness mu1 + mu2
                if loaded:  # the pressed front gives way: the crack runs on with the tip
                    s[State.MAX_DEPTH] += max(dm - s[State.LAST_MATERIAL_DEPTH], 0.0)
                    s[State.TIP_ZONE_BASE] = x_cut - (dm - s[State.MAX_DEPTH])
                else:
                    s[State.MAX_DEPTH] = dm
                    s[State.TIP_ZONE_BASE] = x_cut
                s[State.TIP_ZONE_FORCE] = f_cut
                s[State.TIP_ZONE_DEFLECTION] = x_cut
                s[State.TIP_ZONE_LOADED] = 1.0
        if f_cut == 0.0:
            if f_zone > 0.0:  # pressing the front or relaxing behind it
                s[State.TIP_ZONE_FORCE] = f_zone
                s[State.TIP_ZONE_DEFLECTION] = x_new
            else:  # backed off, withdrawn or outside: unloaded
                s[State.TIP_ZONE_FORCE] = 0.0
                s[State.TIP_ZONE_DEFLECTION] = 0.0
                s[State.TIP_ZONE_LOADED] = 0.0
                s[State.TIP_ZONE_HELD] = 0.0
        s[State.LAST_MATERIAL_DEPTH] = dm
        f_tipzone = s[State.TIP_ZONE_FORCE] if f_cut == 0.0 else 0.0
        f_punct = s[State.BOUNDARY_FORCE] + f_tipzone

        # ---- compression of the tissue ahead of a slow crack (003 Table 4, sec. 4.5): a slow
        # crack does not run smoothly, the tip presses the tissue ahead beyond the cutting force
        # before it gives way (003's rupture force falls with speed, its internal punctures are
        # more frequent at 1 mm/s); the mean extra force tends to Q exp(-v_crack / v_c) over a
        # crack advance l, is held while the needle advances (cutting or pressing a layer),
        # relaxes (Maxwell, tau) while it is held and is let go with the tip zone
        q = s[State.CRACK_COMPRESSION]
        if p[Param.SLOW_CRACK_COMPRESSION] > 0.0:
            if f_cut > 0.0:
                u_tip = ((1.0 - share) * bodies[Body.VELOCITY, tb]
                         + share * bodies[Body.VELOCITY, tb_next])
                target = p[Param.SLOW_CRACK_COMPRESSION] * math.exp(
                    -max(v - u_tip, 0.0) / p[Param.SLOW_CRACK_SPEED])
                advance = max(s[State.MAX_DEPTH] - cut_before, 0.0)
                q += (target - q) * -math.expm1(-advance / p[Param.SLOW_CRACK_LENGTH])
            elif s[State.TIP_ZONE_LOADED] > 0.0 or deforming:
                if not moving:
                    q *= math.exp(-dt / p[Param.SLOW_CRACK_RELAXATION_TIME])
            else:
                q = 0.0
            s[State.CRACK_COMPRESSION] = q
            f_punct += q

        # ---- contact weights (trapezoidal load, 002 Fig. 3) and group sums
        for g in range(groups.shape[0]):
            groups[g, Group.LOAD] = 0.0
            groups[g, Group.BRISTLE_LOAD] = 0.0
            groups[g, Group.BRISTLE_LOAD_BEFORE] = 0.0
            groups[g, Group.TANGENTIAL_BRISTLE_LOAD] = 0.0
            groups[g, Group.TANGENTIAL_BRISTLE_LOAD_BEFORE] = 0.0
        contact_len = 0.0
        for e in range(ne):
            lo = e * h
            cov = contact_end - lo
            if cov > h:
                cov = h
            w = 0.0
            if cov > 0.0:
                w = ts.load_intensity(lo + 0.5 * cov, contact_end, p[Param.RAMP_WIDTH],
                                      int(p[Param.LOAD_PROFILE]), p[Param.LOAD_PLATEAU])
                w *= cov * lp[elem_idx[ElementIndex.LAYER, e], ts.Layer.LOAD_SCALE]
                contact_len += cov
            if w > 0.0:
                if elem[Element.IN_CONTACT, e] == 0.0:  # a new element joins with z = 0
                    elem[Element.BRISTLE, e] = 0.0
                    elem[Element.TANGENTIAL_BRISTLE, e] = 0.0
                    elem[Element.IN_CONTACT, e] = 1.0
                g = elem_idx[ElementIndex.GROUP, e]
                groups[g, Group.LOAD] += w
                groups[g, Group.BRISTLE_LOAD_BEFORE] += w * elem[Element.BRISTLE, e]
                groups[g, Group.TANGENTIAL_BRISTLE_LOAD_BEFORE] += (
                    w * elem[Element.TANGENTIAL_BRISTLE, e])
            else:
                elem[Element.BRISTLE, e] = 0.0
                elem[Element.TANGENTIAL_BRISTLE, e] = 0.0
                elem[Element.IN_CONTACT, e] = 0.0
            elem[Element.LOAD, e] = w

        # ---- bristles travel with the shaft (002: z(0) = 0 where shaft enters the contact):
        # first-order upwind transport of z by the previous step's v_rel, inflow z = 0 at the
        # entry face (inserting) or at the contact end (retracting). In steady sliding on a
        # uniform load it reproduces Model I's leading-edge deficit exactly (002 eq. 9). Both
        # components of the bristle travel so: the shaft moves axially past the tissue.
        for e in range(ne - 1, -1, -1):
            if elem[Element.IN_CONTACT, e] > 0.0:
                cr = (v - bodies[Body.VELOCITY, elem_idx[ElementIndex.BODY, e]]) * dt / h
                if cr > 0.0:
                    for row in (Element.BRISTLE, Element.TANGENTIAL_BRISTLE):
                        z = elem[row, e]
                        upstream = elem[row, e - 1] if e > 0 else 0.0
                        elem[row, e] = z - min(cr, 1.0) * (z - upstream)
        for e in range(ne):
            if elem[Element.IN_CONTACT, e] > 0.0:
                cr = (v - bodies[Body.VELOCITY, elem_idx[ElementIndex.BODY, e]]) * dt / h
                if cr < 0.0:
                    for row in (Element.BRISTLE, Element.TANGENTIAL_BRISTLE):
                        z = elem[row, e]
                        upstream = elem[row, e + 1] if e + 1 < ne else 0.0
                        elem[row, e] = z - min(-cr, 1.0) * (z - upstream)

        for e in range(ne):
            w = elem[Element.LOAD, e]
            if w > 0.0:
                g = elem_idx[ElementIndex.GROUP, e]
                groups[g, Group.BRISTLE_LOAD] += w * elem[Element.BRISTLE, e]
                groups[g, Group.TANGENTIAL_BRISTLE_LOAD] += (
                    w * elem[Element.TANGENTIAL_BRISTLE, e])

        # ---- tissue bodies (implicit, math.md numerical trap) and friction
        f_fric = 0.0
        f_fric_t = 0.0
        w_tot = 0.0
        wu = 0.0
        for b in range(nb):
            w_b = 0.0
            for lyr in range(nl):
                w_b += groups[b * nl + lyr, Group.LOAD]
            # the tip force acts on the material at the tip: shared by the two nodes around it
            # (inside the tissue an internal layer's deflection force too; the surface's, before
            # the first rupture, is 004's needle-against-specimen deflection)
            f_tip = f_cut + f_tipzone + (s[State.BOUNDARY_FORCE] if nextb >= 1 else 0.0)
            if q != 0.0:
                f_tip += q
            f_ext = 0.0
            if b == tb:
                f_ext += (1.0 - share) * f_tip
            if b == tb_next:
                f_ext += share * f_tip
            m_b = bodies[Body.MASS, b]
            k_b = bodies[Body.STIFFNESS, b]
            c_b = bodies[Body.DAMPING, b]
            x_old = bodies[Body.POSITION, b]
            u_old = bodies[Body.VELOCITY, b]
            if p[Param.TISSUE_MOTION] == 0.0:
                u = 0.0
            elif w_b == 0.0:
                u = (m_b * u_old / dt - k_b * x_old + f_ext) / (m_b / dt + k_b * dt + c_b)
            else:
                u = ts.solve_body(v, vt, x_old, u_old, m_b, k_b, c_b, f_ext, b, nl, groups, lp,
                                  dt)
            bodies[Body.VELOCITY, b] = u
            bodies[Body.POSITION, b] = x_old + u * dt
            f_b = 0.0
            for lyr in range(nl):
                g = b * nl + lyr
                if groups[g, Group.LOAD] > 0.0:
                    f, ft, aa, at, ee = ts.group_friction(
                        v - u, vt, groups[g, Group.LOAD], groups[g, Group.BRISTLE_LOAD],
                        groups[g, Group.BRISTLE_LOAD_BEFORE],
                        groups[g, Group.TANGENTIAL_BRISTLE_LOAD],
                        groups[g, Group.TANGENTIAL_BRISTLE_LOAD_BEFORE], lp, lyr, dt)
                    groups[g, Group.UPDATE_OFFSET] = aa
                    groups[g, Group.TANGENTIAL_UPDATE_OFFSET] = at
                    groups[g, Group.UPDATE_DECAY] = ee
                    f_b += f
                    f_fric_t += ft
            bodies[Body.LOAD, b] = w_b
            bodies[Body.FRICTION, b] = f_b
            f_fric += f_b
            w_tot += w_b
            wu += w_b * u
        for e in range(ne):  # exact bristle update per element (math.md)
            if elem[Element.LOAD, e] > 0.0:
                g = elem_idx[ElementIndex.GROUP, e]
                z = elem[Element.BRISTLE, e]
                elem[Element.BRISTLE, e] = (groups[g, Group.UPDATE_OFFSET]
                                            + groups[g, Group.UPDATE_DECAY] * z)
                elem[Element.TANGENTIAL_BRISTLE, e] = (
                    groups[g, Group.TANGENTIAL_UPDATE_OFFSET]
                    + groups[g, Group.UPDATE_DECAY] * elem[Element.TANGENTIAL_BRISTLE, e])
        v_tissue = wu / w_tot if w_tot > 0.0 else 0.0
        if p[Param.LUMPED_TRUTH] > 0.0:  # friction_truth lumped_iii_b (identifiability tests)
            (s[State.LUMPED_BRISTLE], s[State.LUMPED_TANGENTIAL_BRISTLE], f_fric,
             f_fric_t) = ts.lumped_iii_b_step(
                s[State.LUMPED_BRISTLE], s[State.LUMPED_TANGENTIAL_BRISTLE], v - v_tissue, vt,
                dt, contact_len, lp, p[Param.LUMPED_LAMBDA], p[Param.RAMP_WIDTH],
                p[Param.LUMPED_PLATEAU])
        f_int = f_fric + f_cut + f_punct
        s[State.INTERACTION_FORCE] = f_int
        # the shaft's friction torque about the needle axis (the symmetric tip carries none)
        torque_fric = p[Param.NEEDLE_RADIUS] * f_fric_t
        s[State.FRICTION_TORQUE] = torque_fric
        f_inertia = m_needle * a_needle

        # ---- phase (needle_msgs/CuttingForce PHASE_*)
        if deforming:
            phase = 1.0
        elif f_cut > 0.0:
            phase = 2.0
        elif contact_len > 0.0 or in_tissue:
            if v > vstop:
                phase = 3.0
            elif v < -vstop:
                phase = 4.0
            else:
                phase = 5.0
        else:
            phase = 0.0

        # ---- F/T sensor (1 kHz), moving average, wrench
        f_lat = p[Param.LATERAL_FRACTION] * p[Param.TAN_BEVEL] * (f_cut + f_punct)
        th = joints[rb.ServoState.POSITION, ROTATION]
        true_w[0] = f_lat * math.cos(th)
        true_w[1] = f_lat * math.sin(th)
        true_w[2] = f_int + f_inertia
        true_w[3] = -p[Param.NEEDLE_LENGTH] * true_w[1]
        true_w[4] = p[Param.NEEDLE_LENGTH] * true_w[0]
        true_w[5] = torque_fric
        row = k % noise.shape[0]
        win = ring.shape[0]
        slot = k % win
        saturated = 0.0
        for c in range(6):
            if c < 3:
                r, sat = rb.sensor_channel(
                    true_w[c], s[State.BIAS_FORCE_X:State.BIAS_TORQUE_Z + 1], c,
                    p[Param.BIAS_PHI], p[Param.BIAS_SIGMA_FORCE],
                    p[Param.FORCE_NOISE], p[Param.FORCE_RANGE], p[Param.FORCE_RESOLUTION],
                    noise[row, c], noise[row, 6 + c])
            else:
                r, sat = rb.sensor_channel(
                    true_w[c], s[State.BIAS_FORCE_X:State.BIAS_TORQUE_Z + 1], c,
                    p[Param.BIAS_PHI], p[Param.BIAS_SIGMA_TORQUE],
                    p[Param.TORQUE_NOISE], p[Param.TORQUE_RANGE], p[Param.TORQUE_RESOLUTION],
                    noise[row, c], noise[row, 6 + c])
            if sat and c == 2:
                saturated = 1.0
            ring[slot, c] = r
        s[State.FILTER_FILL] = min(s[State.FILTER_FILL] + 1.0, win)
        nfill = int(s[State.FILTER_FILL])
        for c in range(6):
            acc_sum = 0.0
            for q in range(nfill):
                acc_sum += ring[(slot - q) % win, c]
            out[Out.FORCE_X + c] = acc_sum / nfill

        # ---- outputs
        for j in range(5):
            out[Out.RCM_YAW + j] = joints[rb.ServoState.ENCODER, j]
        tip_pose_into(joints[rb.ServoState.POSITION, :], rcm, work, out[Out.TIP_X:Out.TIP_Z + 1],
                      out[Out.QUAT_X:Out.QUAT_W + 1])
        out[Out.TIP_DEPTH] = d
        out[Out.NEEDLE_VELOCITY] = v
        out[Out.NEEDLE_ACCELERATION] = a_needle
        out[Out.TISSUE_VELOCITY] = v_tissue
        out[Out.RELATIVE_VELOCITY] = v - v_tissue
        out[Out.CONTACT_LENGTH] = contact_len
        out[Out.FRICTION_FORCE] = f_fric
        out[Out.CUTTING_FORCE] = f_cut
        out[Out.PUNCTURE_FORCE] = f_punct
        out[Out.INTERACTION_FORCE] = f_int
        out[Out.INERTIAL_FORCE] = f_inertia
        out[Out.PHASE] = phase
        out[Out.MAX_DEPTH] = s[State.MAX_DEPTH]
        out[Out.LAYER] = tip_layer + 1.0 if in_tissue else 0.0
        out[Out.SATURATED] = saturated
        out[Out.TANGENTIAL_FRICTION_FORCE] = f_fric_t
        out[Out.FRICTION_TORQUE] = torque_fric
        out[Out.NEEDLE_SPIN_RATE] = spin
        out[Out.PUNCTURE_EVENT] = event
        out[Out.PUNCTURE_COUNT] = s[State.PUNCTURE_COUNT]
        out[Out.FORCE_Z_TRUE] = f_int + f_inertia
        out[Out.COMMANDED_DEPTH] = cmd[kn, INSERTION] - p[Param.SURFACE_OFFSET]
        out[Out.TIME] = (k + 1) * dt
        out[Out.TIP_MATERIAL_DEPTH] = dm
        out[Out.TIP_TISSUE_DISPLACEMENT] = x_tip
        if rec.shape[0] > 0:
            rec[i, :] = out

