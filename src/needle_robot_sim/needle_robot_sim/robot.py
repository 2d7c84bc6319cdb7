"""Robot hardware models: joint servos, encoders, needle presets and the F/T sensor.

Joint servo (every joint, 1 kHz): a motor driving its load through the transmission, reduced to
the joint: ``M qdd = u - b qd - F_ext`` (for the insertion joint M is the motor rotor inertia
reflected through the lead screw, ``J_m (2 pi / lead)^2``, plus the carriage and the needle
assembly; F_ext is the needle-tissue interaction force). The controller is a discrete PID on
the *encoder* position (derivative on the measurement, first-order filtered; integral with
clamping anti-windup), plus an optional feedforward ``ff (M a_cmd + b v_cmd)``, saturated at the
motor's effort limit. Integration is semi-implicit Euler at the step ``dt``. The real motion
therefore differs from the command (servo lag, quantization-driven jitter, tissue load).

Encoders deliver positions only, quantized to the resolution (nearest count).

F/T sensor (ATI Nano43 SI-9-0.125 class), between carriage and needle holder. ``force.z`` is the
push of the carriage on the needle assembly along +s: noise-free ``force.z = F_int + m a``
(math.md, Conventions). Lateral channels: the bevel's transverse tip force
``lateral_fraction * tan(bevel) * F_tip`` (004: the cutting force has an axial and a transverse
component; most of it is reacted by the tissue, so only a fraction reaches the sensor), along the
bevel direction (rotated by ``needle_rotation``), with torques ``tau_x = -l f_y``,
``tau_y = l f_x`` about the sensor (l = needle length); zero for conical tips. ``torque.z`` is the
shaft's friction torque about the needle axis (``r`` times the tangential friction of a spinning
needle, tissue.py; the symmetric tip carries none; the holder's rotational inertia is not
modelled), which also loads the rotation servo. Each channel adds a
slow bias drift (Ornstein-Uhlenbeck; a random walk when the time constant is 0), white noise,
saturation at the calibrated range (flagged), quantization to the resolution and an optional
moving average over ``filter_window`` 1 kHz samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit

#: Rows of the servo parameter table (one column per joint, ServoConfig's fields): reflected
#: inertia, damping, PID gains, effort limit, position limits, feedforward gain, encoder
#: resolution.
ServoParam = IntEnum('ServoParam', (
    'INERTIA DAMPING KP KI KD EFFORT_LIMIT POSITION_MIN POSITION_MAX FEEDFORWARD RESOLUTION'),
    start=0)
#: Rows of the servo state table (one column per joint): true position, velocity and
#: acceleration, PID integral, filtered encoder velocity, encoder position and its previous value.
ServoState = IntEnum('ServoState', (
    'POSITION VELOCITY ACCELERATION INTEGRAL DERIVATIVE ENCODER ENCODER_PREVIOUS'), start=0)

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class NeedleConfig:
    """Needle (cannula) and holder.

    Attributes:
        mass: needle + holder mass m [kg] (002: 18 GA 44.058 g, 22 GA 13.128 g).
        outer_diameter: outer diameter w_c [m] (18 GA 1.27 mm, 22 GA 0.7176 mm); half of it
            is the radius r of the shaft surface the tissue rubs: a spin omega slides it
            tangentially at ``omega r`` and the tangential friction acts at that lever arm.
        length: hub-to-tip length [m].
        bevel_angle: bevel angle alpha_b [rad] (004: 20 deg).
        tip_type: ``'bevel'`` or ``'conical'`` (002 used conical tips: no lateral tip force).

    """

    mass: float = 0.044058
    outer_diameter: float = 1.27e-3
    length: float = 0.2
    bevel_angle: float = math.radians(20.0)
    tip_type: str = 'bevel'


def _rot_res(gear: float) -> float:
    return _TWO_PI / (2000 * 4 * gear)


@dataclass(frozen=True)
class ServoConfig:
    """Joint servos, one entry per joint in JOINT_NAMES order.

    Defaults (documented choices, no paper values): insertion = Maxon RE 25 class rotor
    (1.08e-6 kg m^2) through a 2 mm lead screw -> 10.7 kg reflected + 0.3 kg carriage (the needle
    mass is added by the simulator); 20 Hz closed-loop bandwidth (kp = M w^2, kd = 1.8 M w,
    ki = kp w / 8); 70 N effort (28.8 mN m, 80 % screw efficiency). RCM joints: 0.05 kg m^2 through
    100:1 harmonic drives, 10 Hz. Rotation: 1e-4 kg m^2, 15 Hz, a continuous joint (limits at
    +-1000 revolutions: a needle spinning at 2 rev/s for over 8 minutes). Stylet: 2 kg
    reflected, 20 Hz.

    Attributes:
        inertia: reflected inertia [kg or kg m^2].
        damping: viscous transmission friction [N s/m or N m s/rad].
        kp, ki, kd: PID gains (SI per joint unit).
        effort_limit: motor effort limit [N or N m].
        position_min, position_max: joint limits [m or rad] (commands are clipped).
        feedforward: feedforward gain on ``M a_cmd + b v_cmd`` [-] (0 disables).
        derivative_cutoff: cutoff of the derivative filter [Hz].

    """

    inertia: tuple[float, ...] = (0.05, 0.05, 11.0, 1e-4, 2.0)
    damping: tuple[float, ...] = (0.5, 0.5, 50.0, 1e-3, 20.0)
    kp: tuple[float, ...] = (197.4, 197.4, 1.737e5, 0.888, 3.158e4)
    ki: tuple[float, ...] = (1550.0, 1550.0, 2.73e6, 10.5, 4.96e5)
    kd: tuple[float, ...] = (5.65, 5.65, 2488.0, 0.017, 452.0)
    effort_limit: tuple[float, ...] = (20.0, 20.0, 70.0, 0.5, 50.0)
    position_min: tuple[float, ...] = (-0.6, -0.6, -0.05, -2000.0 * math.pi, -0.05)
    position_max: tuple[float, ...] = (0.6, 0.6, 0.25, 2000.0 * math.pi, 0.05)
    feedforward: float = 1.0
    derivative_cutoff: float = 200.0


@dataclass(frozen=True)
class EncoderConfig:
    """Encoder resolutions per joint [rad or m per count].

    Defaults: 2000 count/rev encoders with x4 decoding on every motor. RCM joints through 100:1
    harmonic drives: 2 pi / 800000 = 7.854e-6 rad. Insertion and stylet on 2 mm lead screws:
    2e-3 / 8000 = 2.5e-7 m. Needle rotation through a 20:1 gearhead: 2 pi / 160000 = 3.927e-5 rad.

    Attributes:
        resolution: one encoder count per joint (JOINT_NAMES order) [rad or m]; positions are
            quantised to it (0 = not quantised).

    """

    resolution: tuple[float, ...] = (_rot_res(100), _rot_res(100), 2.5e-7, _rot_res(20), 2.5e-7)


@dataclass(frozen=True)
class ForceSensorConfig:
    """ATI Nano43 SI-9-0.125 class F/T sensor model.

    Attributes:
        force_resolution: force resolution [N] (SI-9-0.125: 1/512 N).
        torque_resolution: torque resolution [N m] (1/64 N mm class value, assumed).
        force_noise_std: white noise per 1 kHz sample, forces [N].
        torque_noise_std: white noise, torques [N m].
        bias_std: stationary bias std (OU), or random-walk intensity [N/sqrt(s)] when
            ``bias_time_constant`` is 0; torques use ``bias_std * torque_range / force_range``.
        bias_time_constant: OU correlation time of the bias drift [s] (0: random walk).
        force_range: calibrated force range [N] (SI-9: 9 N); readings saturate there.
        torque_range: calibrated torque range [N m] (0.125 N m).
        filter_window: moving-average window [1 kHz samples] (1: no filter).
        lateral_fraction: fraction of the bevel's transverse tip force reaching the sensor [-].

    """

    force_resolution: float = 1.0 / 512.0
    torque_resolution: float = 1.0 / 64000.0
    force_noise_std: float = 2.0e-3
    torque_noise_std: float = 2.0e-5
    bias_std: float = 5.0e-3
    bias_time_constant: float = 60.0
    force_range: float = 9.0
    torque_range: float = 0.125
    filter_window: int = 1
    lateral_fraction: float = 0.1


@njit(cache=True)
def quantize(x: float, resolution: float) -> float:
    """Nearest encoder count times the resolution."""
    if resolution <= 0.0:
        return x
    return math.floor(x / resolution + 0.5) * resolution


@njit(cache=True)
def servo_step(
    joints: np.ndarray, servo: np.ndarray, cmd_pos: np.ndarray, cmd_vel: np.ndarray,
    cmd_acc: np.ndarray, ext: np.ndarray, deriv_alpha: float, dt: float,
) -> None:
    """One PID + motor/load step for the five joints (in place on ``joints``).

    Args:
        joints: servo state table (rows ServoState), updated.
        servo: servo parameter table (rows ServoParam).
        cmd_pos: commanded positions at the start of the step.
        cmd_vel: commanded velocities.
        cmd_acc: commanded accelerations.
        ext: external load per joint [N or N m] (opposing +q).
        deriv_alpha: derivative filter coefficient ``1 - exp(-2 pi fc dt)``.
        dt: step [s].

    """
    for j in range(5):
        target = min(max(cmd_pos[j], servo[ServoParam.POSITION_MIN, j]),
                     servo[ServoParam.POSITION_MAX, j])
        enc = joints[ServoState.ENCODER, j]
        err = target - enc
        raw_d = (enc - joints[ServoState.ENCODER_PREVIOUS, j]) / dt
        joints[ServoState.DERIVATIVE, j] += deriv_alpha * (
            raw_d - joints[ServoState.DERIVATIVE, j])
        m = servo[ServoParam.INERTIA, j]
        b = servo[ServoParam.DAMPING, j]
        ff = servo[ServoParam.FEEDFORWARD, j] * (m * cmd_acc[j] + b * cmd_vel[j])
        integ = joints[ServoState.INTEGRAL, j] + err * dt
        u = (ff + servo[ServoParam.KP, j] * err + servo[ServoParam.KI, j] * integ
             + servo[ServoParam.KD, j] * (cmd_vel[j] - joints[ServoState.DERIVATIVE, j]))
        lim = servo[ServoParam.EFFORT_LIMIT, j]
        if u > lim:
            u = lim
        elif u < -lim:
            u = -lim
        else:
            joints[ServoState.INTEGRAL, j] = integ  # clamping anti-windup
        a = (u - b * joints[ServoState.VELOCITY, j] - ext[j]) / m
        joints[ServoState.ACCELERATION, j] = a
        joints[ServoState.VELOCITY, j] += a * dt
        joints[ServoState.POSITION, j] += joints[ServoState.VELOCITY, j] * dt
        joints[ServoState.ENCODER_PREVIOUS, j] = enc
        joints[ServoState.ENCODER, j] = quantize(joints[ServoState.POSITION, j],
                                                 servo[ServoParam.RESOLUTION, j])


@njit(cache=True)
def sensor_channel(
    true_value: float, bias: np.ndarray, channel: int, bias_phi: float, bias_sigma: float,
    noise_std: float, value_range: float, resolution: float, n_bias: float, n_white: float,
) -> tuple[float, bool]:
    """One F/T channel sample: bias drift, noise, saturation, quantization.

    Returns:
        (reading, saturated).

    """
    bias[channel] = bias_phi * bias[channel] + bias_sigma * n_bias
    r = true_value + bias[channel] + noise_std * n_white
    sat = False
    if r > value_range:
        r = value_range
        sat = True
    elif r < -value_range:
        r = -value_range
        sat = True
    return quantize(r, resolution), sat
