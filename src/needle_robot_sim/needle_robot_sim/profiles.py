"""The insertion profiles, sampled at the physics step.

Every profile yields the commanded tip depth d(t) (m beyond the tissue surface; the simulator
adds ``tissue.surface_offset`` to get the ``needle_insertion`` joint) and needle rotation, plus
the pre-cut track depth at t = 0. All have a finite duration.

1. ``identification`` (002, Fig. 5a): the needle passes through the slab and its tip is outside
   beyond the far face; ``d = T + outside_distance + d_in sin(2 pi f_in t)``. 002 calls d_in the
   "maximum amplitude", so it is the amplitude (not peak-to-peak). The amplitude is faded in
   with a raised cosine over ``ramp_time`` so the motion starts at rest. Table 1 cases:
   1: 0.05 Hz 25 mm, 2: 0.08 Hz 25 mm, 3: 0.02 Hz 45 mm, 4: 0.05 Hz 45 mm. The defaults give
   ``outside_distance = 50 mm`` (002: "tip placed 5 cm outside"), so at 45 mm the tip stays
   at least 5 mm beyond the face.
2. ``prediction`` (002, Fig. 5b/7): tip starting at ``L0 = 0.5 T = 38 mm`` inside (the track to
   there exists), +-``amplitude`` cycles. ``sequence = 'solid'``: insert first (towards the far
   wall), then retract; ``'dashed'``: the opposite sequence (retract first).
3. ``insert_hold_retract`` (003): constant speed (1.016, 12.7 or 25.4 mm/s) to ``depth``
   (about 90 mm), hold ``hold_time``, retract to the start (trapezoidal velocity,
   ``acceleration``).
4. ``stop_and_rotate``: ``steps`` times: insert ``step_depth``, stop, rotate by
   ``rotation_angle`` (180 deg), pause; then optionally retract.
5. ``velocity_modulated`` (000 eq. 3): ``v = v0 + a w cos(w t)``, i.e.
   ``d = d0 + v0 t + a sin(w t)``, over ``travel`` (``duration = travel / v0``).
6. ``waypoints``: a CSV (columns time, insertion[, rotation], optional header) or YAML file
   (a list of ``{time, insertion, rotation}`` or a mapping of equal-length lists); insertion is
   the ``needle_insertion`` joint value [m]; linear or PCHIP interpolation.
7. ``commanded``: no profile: the robot holds its start pose (tip at ``start_depth``, default
   -5 mm) until commands move it (:mod:`commands`); it runs until stopped (infinite duration).

**Spin** (000's velocity modulations: linear, rotational, oscillatory rotation): with
``insert_hold_retract`` and ``velocity_modulated`` the needle may spin about its axis over the
whole motion (from the start of the insertion to the end of the retraction, the hold included;
not during the settle and end rests); with ``waypoints`` from the first waypoint to the last
(the spin's angle added to the file's rotation: a spinning calibration). ``spin``: ``'none'``
(linear insertion), ``'constant'``
(rotational: ``omega = spin_rate``) or ``'oscillating'`` (oscillatory rotation:
``omega = spin_rate sin(2 pi spin_frequency t)``, the angle swinging between 0 and
``2 spin_rate / (2 pi spin_frequency)``). The rate ramps in and out linearly over
``spin_ramp_time`` at both ends of the motion; the angle is its running integral. 000 rotated
at 60, 300 and 600 rpm (6.3, 31 and 63 rad/s) and oscillated at 1, 2.5 and 5 Hz.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml
from scipy.interpolate import PchipInterpolator

PROFILE_NAMES: tuple[str, ...] = (
    'identification',
    'prediction',
    'insert_hold_retract',
    'stop_and_rotate',
    'velocity_modulated',
    'waypoints',
    'commanded',
)
#: ``profile.spin`` kinds (000: linear, rotational, oscillatory rotation).
SPIN_KINDS: tuple[str, ...] = ('none', 'constant', 'oscillating')
#: The profiles that take a spin.
SPIN_PROFILES: tuple[str, ...] = ('insert_hold_retract', 'velocity_modulated', 'waypoints')


class ProfileError(ValueError):
    """A profile cannot be built from its parameters (bad file, inconsistent values)."""


@dataclass(frozen=True)
class ProfileConfig:
    """Insertion-profile parameters (SI). ``nan`` start depth means the profile's default.

    Attributes:
        name: one of PROFILE_NAMES.
        frequency: f_in [Hz] (identification, prediction).
        amplitude: d_in [m] (identification, prediction).
        cycles: number of sinusoid periods.
        ramp_time: amplitude fade-in [s] (sinusoids).
        outside_distance: identification: mean tip distance beyond the far face [m].
        sequence: prediction: ``'solid'`` (insert first) or ``'dashed'`` (retract first).
        start_depth: tip depth at t = 0 [m] (nan: T + outside_distance, 0.5 T, or -5 mm).
        speed: constant insertion speed [m/s].
        acceleration: acceleration of the trapezoidal moves [m/s^2].
        depth: final tip depth [m] (insert_hold_retract).
        hold_time: hold at depth [s].
        retract: retract at the end (insert_hold_retract, stop_and_rotate).
        settle_time: rest before the motion starts [s].
        end_time: rest after the motion [s].
        step_depth: insertion per step [m] (stop_and_rotate).
        steps: number of steps (stop_and_rotate).
        rotation_angle: needle rotation per stop [rad] (pi = 180 deg).
        rotation_speed: needle rotation speed [rad/s].
        pause_time: pause before and after each rotation [s].
        v0: mean velocity of the modulated insertion [m/s].
        modulation_amplitude: a [m].
        modulation_frequency: w / (2 pi) [Hz].
        travel: distance of the modulated insertion [m].
        spin: needle spin over the motion of insert_hold_retract, velocity_modulated or
            waypoints:
            ``'none'`` (linear), ``'constant'`` (rotational) or ``'oscillating'`` (oscillatory
            rotation, 000).
        spin_rate: spin rate [rad/s]: the constant rate, or the oscillation's peak rate
            (4 pi: 2 rev/s; negative spins the other way).
        spin_frequency: frequency of the oscillating spin [Hz] (000: 1, 2.5, 5 Hz).
        spin_ramp_time: the spin rate's linear ramp in and out at the ends of the motion [s].
        file: waypoint file (CSV or YAML).
        interpolation: ``'linear'`` or ``'pchip'`` (waypoints).
        yaw, pitch: constant RCM angles [rad].

    """

    name: str = 'insert_hold_retract'
    frequency: float = 0.05
    amplitude: float = 0.025
    cycles: float = 4.0
    ramp_time: float = 2.0
    outside_distance: float = 0.05
    sequence: str = 'solid'
    start_depth: float = math.nan
    speed: float = 0.0127
    acceleration: float = 0.2
    depth: float = 0.09
    hold_time: float = 10.0
    retract: bool = True
    settle_time: float = 0.5
    end_time: float = 1.0
    step_depth: float = 0.02
    steps: int = 3
    rotation_angle: float = math.pi
    rotation_speed: float = math.pi / 2.0
    pause_time: float = 1.0
    v0: float = 0.005
    modulation_amplitude: float = 0.5e-3
    modulation_frequency: float = 2.0
    travel: float = 0.06
    spin: str = 'none'
    spin_rate: float = 4.0 * math.pi
    spin_frequency: float = 1.0
    spin_ramp_time: float = 0.2
    file: str = ''
    interpolation: str = 'linear'
    yaw: float = 0.0
    pitch: float = 0.0


class Trajectory(NamedTuple):
    """A sampled profile.

    Attributes:
        time: sample times [s], step dt, from 0 to duration.
        depth: commanded tip depth [m].
        rotation: commanded needle rotation [rad].
        duration: profile duration [s].
        initial_track_depth: depth of the existing track (cut tissue) at t = 0 [m].

    """

    time: np.ndarray
    depth: np.ndarray
    rotation: np.ndarray
    duration: float
    initial_track_depth: float


def _move(start: float, end: float, vmax: float, amax: float, dt: float) -> np.ndarray:
    """Trapezoidal-velocity move sampled at dt (first sample excluded, last = end)."""
    dist = abs(end - start)
    if dist == 0.0:
        return np.empty(0)
    sgn = math.copysign(1.0, end - start)
    t_acc = vmax / amax
    if dist < vmax * t_acc:  # triangular
        t_acc = math.sqrt(dist / amax)
        vmax = amax * t_acc
    t_flat = (dist - vmax * t_acc) / vmax
    total = 2 * t_acc + t_flat
    n = max(1, int(math.ceil(total / dt - 1e-9)))
    t = np.arange(1, n + 1) * (total / n)
    s = np.where(
        t < t_acc,
        0.5 * amax * t**2,
        np.where(
            t < t_acc + t_flat,
            0.5 * vmax * t_acc + vmax * (t - t_acc),
            dist - 0.5 * amax * np.maximum(total - t, 0.0) ** 2,
        ),
    )
    return start + sgn * s


def _hold(value: float, duration: float, dt: float) -> np.ndarray:
    return np.full(max(0, int(round(duration / dt))), value)


def _sinusoid(centre: float, cfg: ProfileConfig, sign: float, dt: float) -> np.ndarray:
    dur = cfg.cycles / cfg.frequency
    t = np.arange(1, int(round(dur / dt)) + 1) * dt
    env = np.where(t < cfg.ramp_time, 0.5 - 0.5 * np.cos(np.pi * t / cfg.ramp_time), 1.0)
    if cfg.ramp_time <= 0.0:
        env = np.ones_like(t)
    return centre + sign * cfg.amplitude * env * np.sin(2 * np.pi * cfg.frequency * t)


def spin_rotation(cfg: ProfileConfig, n: int, dt: float) -> np.ndarray:
    """The needle rotation [rad] over a motion of ``n`` steps after its start (at angle 0).

    The rate is ``spin_rate`` (``'constant'``) or ``spin_rate sin(2 pi spin_frequency t)``
    (``'oscillating'``, t from the motion's start), ramped linearly from and to 0 over
    ``spin_ramp_time`` at both ends; the angle at step k is the sum of the rates of steps
    1..k times dt. ``'none'``: zeros.
    """
    if cfg.spin == 'none' or n == 0:
        return np.zeros(n)
    t = np.arange(1, n + 1) * dt
    rate = np.full(n, cfg.spin_rate)
    if cfg.spin == 'oscillating':
        rate = cfg.spin_rate * np.sin(2.0 * np.pi * cfg.spin_frequency * t)
    if cfg.spin_ramp_time > 0.0:
        end = n * dt
        rate = rate * np.clip(np.minimum(t, end - t) / cfg.spin_ramp_time, 0.0, 1.0)
    return np.cumsum(rate) * dt


def _read_waypoints(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = Path(path)
    if not p.is_file():
        raise ProfileError(f"profile.file: waypoint file '{path}' does not exist")
    rows: list[list[float]] = []
    if p.suffix.lower() in ('.yaml', '.yml'):
        data = yaml.safe_load(p.read_text())
        if isinstance(data, dict) and 'waypoints' in data:
            data = data['waypoints']
        if isinstance(data, dict):
            t = data.get('time', [])
            rows = [
                [float(t[i]), float(data['insertion'][i]),
                 float(data.get('rotation', [0.0] * len(t))[i])]
                for i in range(len(t))
            ]
        elif isinstance(data, list):
            rows = [
                [float(r['time']), float(r['insertion']), float(r.get('rotation', 0.0))]
                for r in data
            ]
    else:
        with p.open(newline='') as fh:
            for rec in csv.reader(fh):
                if not rec or rec[0].strip().startswith('#'):
                    continue
                try:
                    vals = [float(x) for x in rec]
                except ValueError:
                    continue  # header line
                rows.append(vals[:3] + [0.0] * (3 - len(vals[:3])))
    if len(rows) < 2:
        raise ProfileError(f"profile.file: '{path}' needs at least 2 waypoints")
    arr = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(np.diff(arr[:, 0]) <= 0.0):
        raise ProfileError(f"profile.file: '{path}' times must be finite and increasing")
    return arr[:, 0], arr[:, 1], arr[:, 2]


def build_profile(
    cfg: ProfileConfig, *, dt: float, thickness: float, surface_offset: float = 0.0
) -> Trajectory:
    """Sample a profile at the physics step.

    Args:
        cfg: profile parameters.
        dt: physics step [s].
        thickness: tissue thickness T along the path [m] (slab thickness).
        surface_offset: distance from the RCM to the tissue surface [m] (waypoints only).

    Returns:
        The sampled trajectory.

    """
    name = cfg.name
    if cfg.spin not in SPIN_KINDS:
        raise ProfileError(f"profile.spin='{cfg.spin}': must be one of {SPIN_KINDS}")
    if cfg.spin != 'none' and name not in SPIN_PROFILES:
        raise ProfileError(
            f"profile.spin='{cfg.spin}': only the profiles {SPIN_PROFILES} take a spin "
            f"(profile is '{name}'); use profile.spin: none")
    track = 0.0
    rot_parts: list[np.ndarray] | None = None
    if name == 'identification':
        centre = thickness + cfg.outside_distance if math.isnan(cfg.start_depth) else (
            cfg.start_depth)
        parts = [_hold(centre, cfg.settle_time, dt), _sinusoid(centre, cfg, 1.0, dt)]
        track = thickness
        start = centre
    elif name == 'prediction':
        centre = 0.5 * thickness if math.isnan(cfg.start_depth) else cfg.start_depth
        sign = 1.0 if cfg.sequence == 'solid' else -1.0
        parts = [_hold(centre, cfg.settle_time, dt), _sinusoid(centre, cfg, sign, dt)]
        track = centre
        start = centre
    elif name in ('insert_hold_retract', 'stop_and_rotate', 'velocity_modulated'):
        start = -0.005 if math.isnan(cfg.start_depth) else cfg.start_depth
        track = max(start, 0.0)
        parts = [_hold(start, cfg.settle_time, dt)]
        rot_parts = [np.zeros(parts[0].size)]
        if name == 'insert_hold_retract':
            parts.append(_move(start, cfg.depth, cfg.speed, cfg.acceleration, dt))
            parts.append(_hold(cfg.depth, cfg.hold_time, dt))
            if cfg.retract:
                parts.append(_move(cfg.depth, start, cfg.speed, cfg.acceleration, dt))
            rot_parts.append(spin_rotation(cfg, sum(q.size for q in parts[1:]), dt))
        elif name == 'stop_and_rotate':
            depth, angle = start, 0.0
            for _ in range(int(cfg.steps)):
                seg = _move(depth, depth + cfg.step_depth, cfg.speed, cfg.acceleration, dt)
                depth += cfg.step_depth
                parts.append(seg)
                rot_parts.append(np.full(seg.size, angle))
                for _s in range(2):
                    pause = _hold(depth, cfg.pause_time, dt)
                    parts.append(pause)
                    rot_parts.append(np.full(pause.size, angle))
                    if _s == 0:
                        rot = _move(angle, angle + cfg.rotation_angle, cfg.rotation_speed,
                                    10.0 * cfg.rotation_speed, dt)
                        angle += cfg.rotation_angle
                        parts.append(np.full(rot.size, depth))
                        rot_parts.append(rot)
            if cfg.retract:
                seg = _move(depth, start, cfg.speed, cfg.acceleration, dt)
                parts.append(seg)
                rot_parts.append(np.full(seg.size, angle))
        else:
            dur = cfg.travel / cfg.v0
            t = np.arange(1, int(round(dur / dt)) + 1) * dt
            w = 2 * np.pi * cfg.modulation_frequency
            parts.append(start + cfg.v0 * t + cfg.modulation_amplitude * np.sin(w * t))
            rot_parts.append(spin_rotation(cfg, t.size, dt))
    elif name == 'commanded':
        start = -0.005 if math.isnan(cfg.start_depth) else cfg.start_depth
        return Trajectory(np.zeros(1), np.array([start]), np.zeros(1), math.inf,
                          max(start, 0.0))
    elif name == 'waypoints':
        tw, qw, rw = _read_waypoints(cfg.file)
        t = np.arange(0, int(math.floor((tw[-1] - tw[0]) / dt + 1e-9)) + 1) * dt + tw[0]
        if cfg.interpolation == 'pchip':
            q = PchipInterpolator(tw, qw)(t)
            r = PchipInterpolator(tw, rw)(t)
        else:
            q = np.interp(t, tw, qw)
            r = np.interp(t, tw, rw)
        depth = q - surface_offset
        start = float(depth[0])
        turn = r[1:]
        if cfg.spin != 'none':  # the spin over the waypoints' span, on top of the file's
            turn = turn + spin_rotation(cfg, turn.size, dt)
        return _finish([depth[1:]], [turn], start, max(start, 0.0), cfg, dt, float(r[0]))
    else:
        raise ProfileError(f"profile: unknown profile '{name}', allowed: {PROFILE_NAMES}")
    if rot_parts is None:
        rot_parts = [np.zeros(sum(p.size for p in parts))]
    return _finish(parts, rot_parts, start, track, cfg, dt, 0.0)


def _finish(parts: list[np.ndarray], rot_parts: list[np.ndarray], start: float, track: float,
            cfg: ProfileConfig, dt: float, rot_start: float) -> Trajectory:
    depth = np.concatenate([np.array([start])] + parts)
    rot = np.concatenate([np.array([rot_start])] + rot_parts)
    if rot.size != depth.size:
        rot = np.resize(rot, depth.size)
    tail = max(1, int(round(cfg.end_time / dt)))
    depth = np.concatenate([depth, np.full(tail, depth[-1])])
    rot = np.concatenate([rot, np.full(tail, rot[-1])])
    time = np.arange(depth.size) * dt
    return Trajectory(time, depth, rot, float(time[-1]), float(track))
