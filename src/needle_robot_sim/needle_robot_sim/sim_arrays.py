"""The flat arrays the simulator's kernel (:mod:`sim_kernel`) works on: layouts and layout.

:func:`build_arrays` lays a :class:`SimConfig` and its sampled profile out into the arrays the
kernel reads and writes. The scalar vectors and tables are indexed by the layouts below: each is
an ``IntEnum`` whose members are numbered 0, 1, ... in the order of their names, so a layout is
one ordered list of names; numba reads the members as compile-time integer constants.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from needle_robot_sim import robot as rb
from needle_robot_sim import tissue as ts
from needle_robot_sim.kinematics import INSERTION, PITCH, ROTATION, YAW
from needle_robot_sim.profiles import Trajectory
from needle_robot_sim.sim_config import SimConfig
from needle_robot_sim.tissue import LOAD_PROFILES, Group

__all__ = [
    'COMMAND_RING_ROWS',
    'JOINTS',
    'NOISE_BLOCK',
    'QUATERNION',
    'TIP_POSITION',
    'TRUTH',
    'TRUTH_FIELDS',
    'WRENCH',
    'Body',
    'Element',
    'ElementIndex',
    'KernelArrays',
    'Out',
    'Param',
    'State',
    'build_arrays',
]

# ----------------------------------------------------------------------------- layouts
#: Scalar parameters ``p`` (SI): step [s]; tissue surface offset, thickness, load ramp width [m],
#: load plateau intensity [1/m] and load profile kind (tissue.LOAD_*); bodies, layers, elements
#: and element length [m]; tissue motion and tip relaxation flags; stop velocity [m/s]; needle
#: mass [kg], outer diameter [m], tan(bevel / 2), tan(bevel) (0 for
#: a conical tip: no lateral force), length [m]; servo derivative filter coefficient; F/T bias
#: drift factor per step and its force / torque increments, white noise, ranges and resolutions
#: (forces [N], torques [N m]), lateral force fraction; RCM position [m]; the lumped Model III-B
#: truth's flag, lambda and plateau intensity; whether ``cmd`` is a ring of rows indexed by the
#: step modulo its length, written ahead of the kernel (the commanded mode), rather than the
#: whole profile; the slow crack's compression [N] (0: none), its speed scale [m/s], build-up
#: length [m] and relaxation time [s]; the needle's outer radius (the friction's lever arm and
#: the spin's tangential slip per rad/s) [m].
Param = IntEnum('Param', (
    'DT SURFACE_OFFSET THICKNESS RAMP_WIDTH LOAD_PLATEAU LOAD_PROFILE BODIES LAYERS ELEMENTS '
    'ELEMENT_LENGTH TISSUE_MOTION STOP_VELOCITY TIP_RELAXATION NEEDLE_MASS '
    'OUTER_DIAMETER TAN_HALF_BEVEL TAN_BEVEL NEEDLE_LENGTH DERIVATIVE_ALPHA BIAS_PHI '
    'BIAS_SIGMA_FORCE BIAS_SIGMA_TORQUE FORCE_NOISE TORQUE_NOISE FORCE_RANGE TORQUE_RANGE '
    'FORCE_RESOLUTION TORQUE_RESOLUTION LATERAL_FRACTION RCM_X RCM_Y RCM_Z LUMPED_TRUTH '
    'LUMPED_LAMBDA LUMPED_PLATEAU COMMAND_RING SLOW_CRACK_COMPRESSION SLOW_CRACK_SPEED '
    'SLOW_CRACK_LENGTH SLOW_CRACK_RELAXATION_TIME NEEDLE_RADIUS'), start=0)

#: Scalar state ``s``: deepest point cut so far (material coordinates) [m]; index of the next
#: layer boundary to rupture; that boundary's SLS force [N] and deflection [m]; tip-zone force
#: [N], deflection [m] and whether it is loaded; the last step's interaction force [N] (fed
#: back to the insertion servo); puncture count; samples in the F/T moving-average ring; the
#: six F/T channel biases (force xyz [N], torque xyz [N m]); the lumped III-B truth's bristle
#: deflection [m]; the tip zone's deflection when the tip last cut [m]; the layer deflection
#: the cutting tip's load was passed on as [m]; the tip's material depth a step ago [m];
#: whether the needle stopped with the tip zone loaded (cutting resumes once it gives way); the
#: compression force of the tissue ahead of a slow crack [N]; the lumped III-B truth's
#: tangential bristle deflection [m]; the last step's friction torque [N m] (fed back to the
#: rotation servo).
State = IntEnum('State', (
    'MAX_DEPTH NEXT_BOUNDARY BOUNDARY_FORCE BOUNDARY_DEFLECTION TIP_ZONE_FORCE '
    'TIP_ZONE_DEFLECTION TIP_ZONE_LOADED INTERACTION_FORCE PUNCTURE_COUNT FILTER_FILL '
    'BIAS_FORCE_X BIAS_FORCE_Y BIAS_FORCE_Z BIAS_TORQUE_X BIAS_TORQUE_Y BIAS_TORQUE_Z '
    'LUMPED_BRISTLE TIP_ZONE_BASE BOUNDARY_OFFSET LAST_MATERIAL_DEPTH TIP_ZONE_HELD '
    'CRACK_COMPRESSION LUMPED_TANGENTIAL_BRISTLE FRICTION_TORQUE'), start=0)

#: Rows of the tissue-body table (one column per body): position [m], velocity [m/s], normal
#: load of its elements [-], their friction [N], mass [kg], stiffness [N/m], damping [N s/m],
#: the material coordinate of its centre [m] (the node of the tissue's displacement field).
Body = IntEnum('Body', 'POSITION VELOCITY LOAD FRICTION MASS STIFFNESS DAMPING CENTRE',
               start=0)

#: Rows of the element table (one column per friction element): axial bristle deflection z
#: [m], normal load w [-], in contact (1) or not (0), tangential bristle deflection [m].
Element = IntEnum('Element', 'BRISTLE LOAD IN_CONTACT TANGENTIAL_BRISTLE', start=0)

#: Rows of the element index table: the element's (body, layer) group, its body, its layer.
ElementIndex = IntEnum('ElementIndex', 'GROUP BODY LAYER', start=0)

#: The output row, one per step: encoder positions (JOINT_NAMES order), the F/T wrench, the tip
#: position and quaternion (x, y, z, w), then the truth (TRUTH_FIELDS, from TIP_DEPTH on; the
#: extras after NEEDLE_SPIN_RATE, the last InsertionTruth field; after TIME: the tip's material
#: depth and the tissue's displacement there [m]).
Out = IntEnum('Out', (
    'RCM_YAW RCM_PITCH NEEDLE_INSERTION NEEDLE_ROTATION STYLET_INSERTION '
    'FORCE_X FORCE_Y FORCE_Z TORQUE_X TORQUE_Y TORQUE_Z TIP_X TIP_Y TIP_Z '
    'QUAT_X QUAT_Y QUAT_Z QUAT_W '
    'TIP_DEPTH NEEDLE_VELOCITY NEEDLE_ACCELERATION TISSUE_VELOCITY RELATIVE_VELOCITY '
    'CONTACT_LENGTH FRICTION_FORCE CUTTING_FORCE PUNCTURE_FORCE INTERACTION_FORCE '
    'INERTIAL_FORCE PHASE MAX_DEPTH LAYER SATURATED '
    'TANGENTIAL_FRICTION_FORCE FRICTION_TORQUE NEEDLE_SPIN_RATE '
    'PUNCTURE_EVENT PUNCTURE_COUNT FORCE_Z_TRUE COMMANDED_DEPTH TIME '
    'TIP_MATERIAL_DEPTH TIP_TISSUE_DISPLACEMENT'), start=0)
#: Blocks of the output row.
JOINTS = slice(Out.RCM_YAW, Out.STYLET_INSERTION + 1)
WRENCH = slice(Out.FORCE_X, Out.TORQUE_Z + 1)
TIP_POSITION = slice(Out.TIP_X, Out.TIP_Z + 1)
QUATERNION = slice(Out.QUAT_X, Out.QUAT_W + 1)
TRUTH = slice(Out.TIP_DEPTH, len(Out))
#: Truth fields: InsertionTruth's fields (without header) up to ``needle_spin_rate``, then
#: extras.
TRUTH_FIELDS: tuple[str, ...] = tuple(member.name.lower() for member in Out)[TRUTH]

#: Steps per block of noise drawn from the generator.
NOISE_BLOCK = 4096
#: Rows of the commanded mode's command ring: a block of steps (at most a noise block) and the
#: row before it.
COMMAND_RING_ROWS = NOISE_BLOCK + 1


class KernelArrays(NamedTuple):
    """The arrays :func:`run_block` reads and writes, in its argument order.

    Attributes:
        state: scalar state (:class:`State`).
        joints: servo state table (rows ``robot.ServoState``, one column per joint).
        servo: servo parameter table (rows ``robot.ServoParam``).
        elements: element table (rows :class:`Element`, one column per element).
        element_index: element index table (rows :class:`ElementIndex`).
        bodies: tissue-body table (rows :class:`Body`).
        groups: (body, layer) group table (columns ``tissue.Group``).
        layers: per-layer parameters (columns ``tissue.Layer``).
        params: scalar parameters (:class:`Param`).
        commands: commanded joint positions (columns 0-4) and velocities (5-9) per step.
        noise: standard normal draws of the current noise block (NOISE_BLOCK, 12): bias
            increments (columns 0-5) and white noise (6-11) per F/T channel.
        ring: moving-average ring of the F/T samples (filter_window, 6).
        work: 3x3 rotation scratch.
        scratch: commanded accelerations (0-4), external joint loads (5-9), the noise-free
            wrench (10-15).
        out: the output row (:class:`Out`), the last step's outputs.

    """

    state: np.ndarray
    joints: np.ndarray
    servo: np.ndarray
    elements: np.ndarray
    element_index: np.ndarray
    bodies: np.ndarray
    groups: np.ndarray
    layers: np.ndarray
    params: np.ndarray
    commands: np.ndarray
    noise: np.ndarray
    ring: np.ndarray
    work: np.ndarray
    scratch: np.ndarray
    out: np.ndarray


def build_arrays(cfg: SimConfig, trajectory: Trajectory) -> KernelArrays:
    """Lay a configuration and its sampled profile out into the kernel's arrays (at step 0)."""
    t = cfg.tissue
    n = cfg.elements
    nl = t.n_layers
    nb = t.bodies
    h = t.thickness / n
    lp = t.layer_table()
    centres = (np.arange(n) + 0.5) * h
    layer = np.searchsorted(np.asarray(t.layer_depths), centres, side='right') - 1
    body = np.minimum((np.arange(n) * nb) // n, nb - 1)
    elem_idx = np.ascontiguousarray(
        np.vstack([body * nl + layer, body, layer]).astype(np.int64))
    elem = np.zeros((len(Element), n))
    groups = np.zeros((nb * nl, len(Group)))
    seg = np.bincount(body, minlength=nb) * h / t.thickness
    bodies = np.zeros((len(Body), nb))
    bodies[Body.MASS] = t.mass * seg
    bodies[Body.STIFFNESS] = t.stiffness * seg
    bodies[Body.DAMPING] = t.damping * seg
    bodies[Body.CENTRE] = [h * 0.5 * (np.flatnonzero(body == b)[0] + np.flatnonzero(body == b)[-1]
                                      + 1) for b in range(nb)]
    kind = LOAD_PROFILES[t.load_profile]
    ndl = cfg.needle
    se = cfg.sensor
    p = np.zeros(len(Param))
    p[Param.DT] = cfg.dt
    p[Param.SURFACE_OFFSET] = t.surface_offset
    p[Param.THICKNESS] = t.thickness
    p[Param.RAMP_WIDTH] = t.ramp_width
    p[Param.LOAD_PLATEAU] = ts.plateau_intensity(t.reference_length, t.ramp_width, kind)
    p[Param.LOAD_PROFILE] = kind
    p[Param.BODIES], p[Param.LAYERS], p[Param.ELEMENTS], p[Param.ELEMENT_LENGTH] = nb, nl, n, h
    p[Param.TISSUE_MOTION] = float(t.motion)
    p[Param.STOP_VELOCITY] = t.stop_velocity
    p[Param.TIP_RELAXATION] = float(t.tip_relaxation)
    p[Param.NEEDLE_MASS] = ndl.mass
    p[Param.OUTER_DIAMETER] = ndl.outer_diameter
    p[Param.TAN_HALF_BEVEL] = math.tan(0.5 * ndl.bevel_angle)
    p[Param.TAN_BEVEL] = math.tan(ndl.bevel_angle) if ndl.tip_type == 'bevel' else 0.0
    p[Param.NEEDLE_LENGTH] = ndl.length
    p[Param.DERIVATIVE_ALPHA] = 1.0 - math.exp(
        -2.0 * math.pi * cfg.servo.derivative_cutoff * cfg.dt)
    if se.bias_time_constant > 0.0:
        phi = math.exp(-cfg.dt / se.bias_time_constant)
        p[Param.BIAS_PHI] = phi
        p[Param.BIAS_SIGMA_FORCE] = se.bias_std * math.sqrt(1.0 - phi * phi)
    else:
        p[Param.BIAS_PHI] = 1.0
        p[Param.BIAS_SIGMA_FORCE] = se.bias_std * math.sqrt(cfg.dt)
    p[Param.BIAS_SIGMA_TORQUE] = p[Param.BIAS_SIGMA_FORCE] * se.torque_range / se.force_range
    p[Param.FORCE_NOISE], p[Param.TORQUE_NOISE] = se.force_noise_std, se.torque_noise_std
    p[Param.FORCE_RANGE], p[Param.TORQUE_RANGE] = se.force_range, se.torque_range
    p[Param.FORCE_RESOLUTION] = se.force_resolution
    p[Param.TORQUE_RESOLUTION] = se.torque_resolution
    p[Param.LATERAL_FRACTION] = se.lateral_fraction
    p[Param.RCM_X:Param.RCM_Z + 1] = cfg.rcm_position
    p[Param.LUMPED_TRUTH] = float(t.friction_truth == 'lumped_iii_b')
    p[Param.LUMPED_LAMBDA] = t.lumped_lambda
    p[Param.LUMPED_PLATEAU] = ts.plateau_intensity(t.reference_length, t.ramp_width,
                                                   ts.LOAD_ISOSCELES)
    p[Param.SLOW_CRACK_COMPRESSION] = t.slow_crack_compression
    p[Param.SLOW_CRACK_SPEED] = t.slow_crack_speed
    p[Param.SLOW_CRACK_LENGTH] = t.slow_crack_length
    p[Param.SLOW_CRACK_RELAXATION_TIME] = t.slow_crack_relaxation_time
    p[Param.NEEDLE_RADIUS] = 0.5 * ndl.outer_diameter
    # servo table; the needle assembly moves with the insertion carriage
    sv = cfg.servo
    servo = np.zeros((len(rb.ServoParam), 5))
    servo[rb.ServoParam.INERTIA] = sv.inertia
    servo[rb.ServoParam.INERTIA, INSERTION] += ndl.mass
    servo[rb.ServoParam.DAMPING] = sv.damping
    servo[rb.ServoParam.KP], servo[rb.ServoParam.KI], servo[rb.ServoParam.KD] = sv.kp, sv.ki, sv.kd
    servo[rb.ServoParam.EFFORT_LIMIT] = sv.effort_limit
    servo[rb.ServoParam.POSITION_MIN] = sv.position_min
    servo[rb.ServoParam.POSITION_MAX] = sv.position_max
    servo[rb.ServoParam.FEEDFORWARD] = sv.feedforward
    servo[rb.ServoParam.RESOLUTION] = cfg.encoder.resolution
    # commands: positions and velocities of the 5 joints
    tr = trajectory
    m = tr.depth.size
    cmd = np.zeros((m, 10))
    cmd[:, YAW] = cfg.profile.yaw
    cmd[:, PITCH] = cfg.profile.pitch
    cmd[:, INSERTION] = tr.depth + t.surface_offset
    cmd[:, ROTATION] = tr.rotation
    if m > 1:
        cmd[:, 5:10] = np.gradient(cmd[:, 0:5], cfg.dt, axis=0)
    if cfg.profile.name == 'commanded':  # a ring the commander writes ahead of the kernel
        cmd = np.repeat(cmd[:1], COMMAND_RING_ROWS, axis=0)
        p[Param.COMMAND_RING] = 1.0
    cmd = np.ascontiguousarray(cmd)
    joints = np.zeros((len(rb.ServoState), 5))
    joints[rb.ServoState.POSITION] = np.clip(cmd[0, 0:5], sv.position_min, sv.position_max)
    for j in range(5):
        joints[rb.ServoState.ENCODER, j] = rb.quantize(joints[rb.ServoState.POSITION, j],
                                                       servo[rb.ServoParam.RESOLUTION, j])
    joints[rb.ServoState.ENCODER_PREVIOUS] = joints[rb.ServoState.ENCODER]
    # initial tissue state: existing track (pre-cut) and ruptured boundaries
    s = np.zeros(len(State))
    track = tr.initial_track_depth
    s[State.MAX_DEPTH] = max(track, 0.0)
    if track > 0.0:
        s[State.NEXT_BOUNDARY] = float(np.sum(np.asarray(t.layer_depths) < track))
    noise = np.empty((NOISE_BLOCK, 12))
    ring = np.zeros((se.filter_window, 6))
    work = np.zeros((3, 3))
    scratch = np.zeros(16)
    out = np.zeros(len(Out))
    out[JOINTS] = joints[rb.ServoState.ENCODER]
    out[Out.QUAT_W] = 1.0
    return KernelArrays(s, joints, servo, elem, elem_idx, bodies, groups, lp, p, cmd, noise,
                        ring, work, scratch, out)
