"""The simulator's public API: :class:`Simulator` and its allocation-free 1 kHz step.

Each step (``dt``, default 1 ms = the joint-state rate):

1. the joint servos (:mod:`robot`) track the profile command; the insertion joint feels the
   previous step's needle-tissue interaction force (the reflected motor inertia makes this
   explicit coupling stable);
2. the tissue (:mod:`tissue`) is advanced with the new needle position and velocity: boundary
   deformation / rupture (SLS), cutting at the crack front, tip-zone relaxation, contact weights,
   implicit tissue-body velocities and the exact per-element bristle update;
3. the F/T sensor produces its 1 kHz reading; every ``wrench_decimation``-th step (200 Hz) is a
   wrench sample (``wrench_due``);
4. encoders, tip pose and the truth record are written into one preallocated output array
   (``joint_positions``, ``wrench``, ``tip_pose`` and ``truth`` are views of it).

With ``profile: commanded`` there is no profile: :attr:`Simulator.commander` (:mod:`commands`)
takes trajectories and velocity set-points and writes the servos' reference ahead of each
block of steps; the run has no end.

The whole step runs in one numba kernel (:mod:`sim_kernel`); noise comes from a
``numpy.random.Generator`` seeded by ``seed`` in blocks, so equal seeds and parameters give
bit-identical outputs. The configuration (:class:`SimConfig`, presets, parameter names) is
:mod:`sim_config`; this module re-exports it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterator, Mapping
from typing import Any, NamedTuple

import numpy as np

from needle_robot_sim.commands import Commander
from needle_robot_sim.kinematics import JOINT_NAMES, ROTATION
from needle_robot_sim.profiles import ProfileError, Trajectory, build_profile
from needle_robot_sim.sim_arrays import (
    JOINTS,
    NOISE_BLOCK,
    QUATERNION,
    TIP_POSITION,
    TRUTH,
    TRUTH_FIELDS,
    WRENCH,
    Out,
    Param,
    build_arrays,
)
from needle_robot_sim.sim_config import (
    PRESET_NAMES,
    SimConfig,
    SimConfigError,
    load_preset,
    parameter_names,
    replace_config,
)
from needle_robot_sim.sim_kernel import run_block

__all__ = [
    'JOINT_NAMES',
    'PRESET_NAMES',
    'TRUTH_FIELDS',
    'Recording',
    'SimConfig',
    'SimConfigError',
    'Simulator',
    'TipPose',
    'Truth',
    'load_preset',
    'parameter_names',
    'replace_config',
]

_INT_FIELDS = frozenset({'phase', 'layer', 'puncture_count'})
_BOOL_FIELDS = frozenset({'saturated', 'puncture_event'})


class TipPose(NamedTuple):
    """Tip pose views (updated in place every step).

    Attributes:
        position: tip position in the world frame [m] (3,).
        quaternion: tip orientation (x, y, z, w) (4,).

    """

    position: np.ndarray
    quaternion: np.ndarray


class Truth:
    """Live view of the ground-truth record (InsertionTruth fields plus extras).

    Attributes are read from the simulator's output array on access: ``tip_depth`` [m],
    ``needle_velocity`` [m/s], ``needle_acceleration`` [m/s^2], ``tissue_velocity`` [m/s],
    ``relative_velocity`` [m/s], ``contact_length`` [m], ``friction_force``, ``cutting_force``,
    ``puncture_force``, ``interaction_force``, ``inertial_force`` [N], ``phase`` (int, PHASE_*),
    ``max_depth`` [m], ``layer`` (int, 0 outside), ``saturated`` (bool),
    ``tangential_friction_force`` [N], ``friction_torque`` [N m], ``needle_spin_rate`` [rad/s];
    extras
    ``puncture_event`` (bool, a rupture this step), ``puncture_count`` (int), ``force_z_true``
    (noise-free force.z [N]), ``commanded_depth`` [m], ``time`` [s].
    """

    __slots__ = ('_out',)

    def __init__(self, out: np.ndarray) -> None:
        """Wrap the simulator's output array ``out``."""
        self._out = out

    def __getattr__(self, name: str) -> Any:
        """Read truth field ``name``."""
        try:
            i = TRUTH_FIELDS.index(name)
        except ValueError:
            raise AttributeError(name) from None
        value = float(self._out[TRUTH.start + i])
        if name in _INT_FIELDS:
            return int(value)
        if name in _BOOL_FIELDS:
            return value != 0.0
        return value

    @property
    def array(self) -> np.ndarray:
        """The truth values as a float array view in TRUTH_FIELDS order."""
        return self._out[TRUTH]

    def as_dict(self) -> dict[str, Any]:
        """Snapshot of all fields."""
        return {name: getattr(self, name) for name in TRUTH_FIELDS}

    def __repr__(self) -> str:
        """Show all fields."""
        return f'Truth({self.as_dict()})'


class Recording(NamedTuple):
    """Per-step outputs of :meth:`Simulator.run` with ``record=True``.

    Attributes:
        time: step end times [s] (n,).
        joint_positions: encoder positions (n, 5).
        wrench: sensor wrench (n, 6) (force xyz, torque xyz; every step, decimate for 200 Hz).
        tip_position: (n, 3); tip_quaternion: (n, 4).
        truth: dict of TRUTH_FIELDS -> (n,) arrays.
        commands: the servos' reference at the step end times (n, 10): joint positions
            (JOINT_NAMES order), then their velocities.

    """

    time: np.ndarray
    joint_positions: np.ndarray
    wrench: np.ndarray
    tip_position: np.ndarray
    tip_quaternion: np.ndarray
    truth: dict[str, np.ndarray]
    commands: np.ndarray


class Simulator:
    """The simulated robot, F/T sensor and tissue.

    Args:
        config: a :class:`SimConfig`, or a parameter mapping for :meth:`SimConfig.from_parameters`.

    Attributes:
        config: the configuration.
        duration: profile duration [s].
        dt: physics step [s].
        joint_positions: encoder positions (5,) in JOINT_NAMES order (view, updated in place).
        wrench: F/T reading (force xyz [N], torque xyz [N m]) (view).
        tip_pose: :class:`TipPose` views.
        truth: :class:`Truth` view.
        trajectory: the sampled profile (commanded: the start pose, infinite duration).
        commander: the :class:`Commander` of ``profile: commanded``, else None.

    """

    def __init__(self, config: SimConfig | Mapping[str, Any]) -> None:
        """Build the simulator (see the class docstring)."""
        cfg = config if isinstance(config, SimConfig) else SimConfig.from_parameters(config)
        self.config = cfg
        self.dt = cfg.dt
        t = cfg.tissue
        try:
            self.trajectory: Trajectory = build_profile(
                cfg.profile, dt=cfg.dt, thickness=t.thickness, surface_offset=t.surface_offset)
        except ProfileError as exc:
            raise SimConfigError(str(exc)) from exc
        turned = self.trajectory.rotation
        lo, hi = cfg.servo.position_min[ROTATION], cfg.servo.position_max[ROTATION]
        if turned.size and (turned.min() < lo or turned.max() > hi):
            raise SimConfigError(
                f'profile: the needle turns to [{turned.min():g}, {turned.max():g}] rad, beyond '
                f'its joint limits robot.position_min/max = [{lo:g}, {hi:g}] rad (needle_rotation)'
                '; lower profile.spin_rate or widen the limits')
        self.duration = self.trajectory.duration
        self._rng = np.random.Generator(np.random.PCG64(cfg.seed))
        self._arrays = build_arrays(cfg, self.trajectory)
        self.commander: Commander | None = None
        if self._arrays.params[Param.COMMAND_RING] > 0.0:
            self.commander = Commander(cfg.command, cfg.servo.position_min,
                                       cfg.servo.position_max, cfg.dt,
                                       self._arrays.commands[0, 0:5])
        self._out = self._arrays.out
        self.joint_positions = self._out[JOINTS]
        self.wrench = self._out[WRENCH]
        self.tip_pose = TipPose(self._out[TIP_POSITION], self._out[QUATERNION])
        self.truth = Truth(self._out)
        self._no_rec = np.zeros((0, len(Out)))
        self._k = 0

    # -- stepping
    @property
    def time(self) -> float:
        """Simulated time [s] at the end of the last step."""
        return self._k * self.dt

    @property
    def step_count(self) -> int:
        """Number of steps taken."""
        return self._k

    @property
    def wrench_due(self) -> bool:
        """True when the last step produced a wrench (200 Hz) sample."""
        return self._k > 0 and self._k % self.config.wrench_decimation == 0

    @property
    def done(self) -> bool:
        """True once the profile's duration has been simulated."""
        return self._k * self.dt >= self.duration - 1e-12

    @property
    def n_steps(self) -> int:
        """Number of steps in the profile's duration (commanded: ``sys.maxsize``)."""
        if math.isinf(self.duration):
            return sys.maxsize
        return int(round(self.duration / self.dt))

    def _advance(self, n: int, rec: np.ndarray, commands: np.ndarray | None = None) -> None:
        done = 0
        while done < n:
            k = self._k
            if k % NOISE_BLOCK == 0:
                self._rng.standard_normal(out=self._arrays.noise)
            chunk = min(n - done, NOISE_BLOCK - k % NOISE_BLOCK)
            target = rec[done:done + chunk] if rec.shape[0] else rec
            if self.commander is not None:
                self.commander.fill(self._arrays.commands, k, chunk)
            run_block(k, chunk, *self._arrays, target)
            if commands is not None:  # the reference rows of steps k+1 .. k+chunk
                rows = np.arange(k + 1, k + chunk + 1)
                table = self._arrays.commands
                rows = rows % table.shape[0] if self.commander is not None else np.minimum(
                    rows, table.shape[0] - 1)
                commands[done:done + chunk] = table[rows]
            self._k += chunk
            done += chunk

    def step(self) -> None:
        """Advance one physics step (1 ms by default)."""
        k = self._k
        if k % NOISE_BLOCK == 0:
            self._rng.standard_normal(out=self._arrays.noise)
        if self.commander is not None:
            self.commander.fill(self._arrays.commands, k, 1)
        run_block(k, 1, *self._arrays, self._no_rec)
        self._k = k + 1

    def run(self, n_steps: int | None = None, *, record: bool = False) -> Recording | None:
        """Advance ``n_steps`` steps (default: to the end of the profile).

        Args:
            n_steps: number of steps (required with ``profile: commanded``: it has no end).
            record: return every step's outputs.

        Returns:
            A :class:`Recording` when ``record`` is True, else None.

        """
        if n_steps is None:
            if self.commander is not None:
                raise SimConfigError('profile commanded: Simulator.run needs n_steps (the '
                                     'commanded run has no end)')
            n_steps = max(0, self.n_steps - self._k)
        rec = np.zeros((n_steps, len(Out))) if record else self._no_rec
        commands = np.zeros((n_steps, 10)) if record else None
        self._advance(n_steps, rec, commands)
        if not record:
            return None
        assert commands is not None
        truth = {name: rec[:, TRUTH.start + i] for i, name in enumerate(TRUTH_FIELDS)}
        return Recording(rec[:, Out.TIME], rec[:, JOINTS], rec[:, WRENCH], rec[:, TIP_POSITION],
                         rec[:, QUATERNION], truth, commands)

    def samples(self) -> Iterator[Simulator]:
        """Step to the end of the profile, yielding the simulator at each wrench sample."""
        while not self.done:
            self.step()
            if self.wrench_due:
                yield self
