"""Rerun views of a needle insertion: time series, friction loops, cutting vs depth, 3D robot.

Pure core (no rclpy): the ``rerun_view`` tool feeds it plain values, from live topics or from a
bag. Everything goes through column batches (`rerun.RecordingStream.send_columns`): the offline
path hands whole arrays to the ``log_*_batch`` methods; the live path appends one message at a
time with the ``add_*`` methods and calls `NeedleRerunLogger.flush` a few times a second.

Timelines (`STAMP_TIMELINE`, `LOG_TIMELINE`): the message ``header.stamp`` (a duration from zero
for simulated time, a timestamp when the stamps are Unix time) and the log time (bag record time,
or reception time live). Rerun's own automatic ``log_time``/``log_tick`` are turned off on the
recording so that ``log_time`` is only ours.

Every entity path the logger writes is listed, with its meaning and unit, in `ENTITY_PATHS`.
2D views in Rerun have y pointing down, so the loop views draw the force negated (force up).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = [
    'ANALYTICS_OPT_IN',
    'ENTITY_PATHS',
    'JOINT_ENTITY_PATHS',
    'LOG_TIMELINE',
    'PHASE_NAMES',
    'ROBOT_ENTITY_PATHS',
    'STAMP_TIMELINE',
    'STATIC_ENTITY_PATHS',
    'NeedleRerunLogger',
    'TissueSlab',
    'build_blueprint',
    'disable_analytics',
    'estimate_surface_offset',
    'log_run',
    'missing_sources',
    'synthetic_run',
]

#: Timeline of the message header stamps.
STAMP_TIMELINE = 'stamp'
#: Timeline of the log (bag record / reception) times.
LOG_TIMELINE = 'log_time'

#: needle_msgs/CuttingForce PHASE_* constants, by value.
PHASE_NAMES: tuple[str, ...] = (
    'outside', 'deforming', 'cutting', 'sliding', 'retracting', 'stopped',
)

# Joint names in JointState order (ros-contract.md, Joint states); the same tuple as
# needle_robot_sim.kinematics.JOINT_NAMES, repeated so this module imports without it.
_JOINTS: tuple[str, ...] = (
    'rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion',
)
_INSERTION = 2

#: Per-joint position series, ``/joints/<name>``.
JOINT_ENTITY_PATHS: dict[str, str] = {
    f'/joints/{name}': f'joint position {name} [{"m" if "insertion" in name else "rad"}]'
    for name in _JOINTS
}

#: Every time-indexed entity the logger writes: path -> what it holds [unit] (source topic).
ENTITY_PATHS: dict[str, str] = {
    # Wrench (geometry_msgs/WrenchStamped, /needle/wrench)
    '/wrench/force': 'wrench force x, y, z [N] (wrench)',
    '/wrench/torque': 'wrench torque x, y, z [N m] (wrench)',
    '/forces/measured': 'axial force force.z [N] (wrench)',
    # needle_msgs/CuttingForce (/needle/cutting_force)
    '/forces/estimate/interaction': 'interaction force F_int [N] (cutting_force)',
    '/forces/estimate/friction': 'friction force the cutting estimator used [N] (cutting_force)',
    '/forces/estimate/cutting': 'tip cutting force F_c [N] (cutting_force)',
    '/forces/estimate/inertial': 'inertial force m*a [N] (cutting_force)',
    '/forces/punctures': 'interaction force at detected punctures [N], markers (cutting_force)',
    '/tip_depth/estimate': 'estimated tip depth [m] (cutting_force)',
    '/phase/estimate': 'estimated phase, PHASE_* value (cutting_force)',
    # needle_msgs/InsertionTruth (/needle/sim/truth)
    '/forces/truth/interaction': 'true interaction force [N] (sim/truth)',
    '/forces/truth/friction': 'true friction force [N] (sim/truth)',
    '/forces/truth/cutting': 'true cutting force [N] (sim/truth)',
    '/forces/truth/inertial': 'true inertial force [N] (sim/truth)',
    '/forces/truth/puncture': 'true puncture (deformation) force [N] (sim/truth)',
    '/velocity/truth/needle': 'true needle velocity [m/s] (sim/truth)',
    '/velocity/truth/relative': 'true needle-tissue relative velocity [m/s] (sim/truth)',
    '/acceleration/truth': 'true needle acceleration [m/s^2] (sim/truth)',
    '/contact_length/truth': 'true contact length [m] (sim/truth)',
    '/tip_depth/truth': 'true tip depth [m] (sim/truth)',
    '/phase/truth': 'true phase, PHASE_* value (sim/truth)',
    # needle_msgs/VelocityEstimate (/needle/velocity)
    '/velocity/fast': 'fast observer velocity v_f [m/s] (velocity)',
    '/velocity/slow': 'slow observer velocity v_s [m/s] (velocity)',
    '/acceleration/estimate': 'observer acceleration [m/s^2] (velocity)',
    '/position/insertion': 'observer insertion position [m] (velocity)',
    # needle_msgs/FrictionEstimate (/needle/friction)
    '/friction/force': 'friction model force F_f [N] (friction)',
    '/friction/bristle_state': 'mean bristle deflection z [m] (friction)',
    '/friction/normal_load': 'normalised normal load F_n(L) [-] (friction)',
    '/friction/relative_velocity': 'relative velocity driving the model [m/s] (friction)',
    '/contact_length/estimate': 'estimated contact length [m] (friction)',
    # Loops (2D points, one per sample, accumulated by the views' time range; y = -force)
    '/loops/slow/estimate': 'friction F_f [N] against v_s [mm/s] (friction + velocity)',
    '/loops/slow/truth': 'true friction [N] against true relative velocity [mm/s] (sim/truth)',
    '/loops/fast/estimate': 'friction F_f [N] against v_f [mm/s] (friction + velocity)',
    '/loops/fast/truth': 'true friction [N] against true needle velocity [mm/s] (sim/truth)',
    '/cutting_vs_depth/estimate': 'cutting force F_c [N] against tip depth [mm] '
                                  '(cutting_force)',
    '/cutting_vs_depth/truth': 'true cutting force [N] against true tip depth [mm] (sim/truth)',
    # Events
    '/events': 'text log: phase changes and punctures (cutting_force, sim/truth)',
    # 3D robot, downsampled (joint_states through needle_robot_sim forward kinematics)
    '/robot/needle': 'needle line from base to tip [m] (joint_states)',
    '/robot/tip': 'needle tip point [m] (joint_states)',
    '/robot/axial_force': 'force.z drawn along the needle axis at the tip, 1 cm/N (wrench)',
    **JOINT_ENTITY_PATHS,
}

#: Time-indexed entities of the 3D robot view (downsampled joint states).
ROBOT_ENTITY_PATHS: tuple[str, ...] = tuple(p for p in ENTITY_PATHS if p.startswith('/robot/'))

#: Static entities: world frame, RCM point, tissue slab, and the series styles.
STATIC_ENTITY_PATHS: dict[str, str] = {
    '/robot': 'world frame, z up, origin at the RCM',
    '/robot/rcm': 'remote centre of motion point',
    '/robot/tissue': 'tissue slab below the RCM (when its surface offset is known)',
}

#: Which topic feeds which entities (for "missing topic" reports).
SOURCE_ENTITIES: dict[str, tuple[str, ...]] = {
    'joint_states': tuple(p for p in ENTITY_PATHS if p.startswith(('/joints/', '/robot/'))
                          and p != '/robot/axial_force'),
    'wrench': ('/wrench/force', '/wrench/torque', '/forces/measured', '/robot/axial_force'),
    'velocity': ('/velocity/fast', '/velocity/slow', '/acceleration/estimate',
                 '/position/insertion'),
    'friction': tuple(p for p in ENTITY_PATHS if p.startswith('/friction/'))
    + ('/contact_length/estimate', '/loops/slow/estimate', '/loops/fast/estimate'),
    'cutting_force': tuple(p for p in ENTITY_PATHS
                           if 'estimate' in p and p.startswith(('/forces/', '/tip_depth',
                                                                '/phase', '/cutting')))
    + ('/forces/punctures',),
    'sim/truth': tuple(p for p in ENTITY_PATHS if '/truth' in p),
}

_COLORS = {
    'measured': (160, 160, 160), 'interaction': (31, 119, 180), 'friction': (44, 160, 44),
    'cutting': (214, 39, 40), 'inertial': (148, 103, 189), 'puncture': (255, 127, 14),
}
_TRUTH_DIM = 0.55
_MM = 1e3  # the 2D loop views draw velocities and depths in mm(/s) so both axes have similar spans


#: Set to ``1`` to let the rerun processes the suite starts send Rerun's usage analytics.
ANALYTICS_OPT_IN = 'NEEDLE_RERUN_ANALYTICS'


def disable_analytics(env: dict[str, str] | None = None) -> dict[str, str]:
    """Turn off Rerun's anonymous usage analytics for this process and the processes it starts.

    In rerun 0.41 the analytics pipeline (in the ``rerun`` CLI and viewer; the Python logging
    SDK itself sends none) is skipped when the environment variable ``CI`` is set (any value)
    and ``FORCE_RERUN_ANALYTICS`` is not, or when the user config
    (``$XDG_CONFIG_HOME/rerun/analytics.json``, ``rerun analytics disable``) says
    ``analytics_enabled: false``. ``RERUN_ANALYTICS_ENABLED`` is not read by this version. So we
    set ``CI=1`` (keeping an existing value), drop ``FORCE_RERUN_ANALYTICS``, and leave the
    user's config alone. With ``NEEDLE_RERUN_ANALYTICS=1`` in ``env`` nothing is changed: the
    user's own Rerun config (``rerun analytics enable|disable``) decides.

    Args:
        env: Environment to update; `os.environ` by default.

    Returns:
        The updated environment.

    """
    import os

    target: Any = os.environ if env is None else env
    if target.get(ANALYTICS_OPT_IN, '').strip() == '1':
        return target
    target.setdefault('CI', '1')
    target.pop('FORCE_RERUN_ANALYTICS', None)
    return target


@dataclass(frozen=True)
class TissueSlab:
    """Tissue slab drawn in the 3D view (world frame, origin at the RCM, z up).

    Attributes:
        surface_offset: distance from the RCM down to the tissue surface [m].
        thickness: slab thickness [m].
        width: lateral extent of the drawn slab [m].

    """

    surface_offset: float
    thickness: float = 0.12
    width: float = 0.15


def estimate_surface_offset(
    insertion_stamps: np.ndarray,
    insertion: np.ndarray,
    depth_stamps: np.ndarray,
    tip_depth: np.ndarray,
) -> float | None:
    """Distance RCM -> tissue surface along the needle from insertion and tip-depth samples.

    ``tip_depth = insertion - surface_offset`` (ros-contract.md, InsertionTruth), so the offset
    is the median of ``insertion(t) - tip_depth(t)`` at the depth stamps.

    Args:
        insertion_stamps: stamps of the insertion samples [s], increasing.
        insertion: needle_insertion joint positions [m].
        depth_stamps: stamps of the tip-depth samples [s].
        tip_depth: tip depths [m].

    Returns:
        The offset [m], or None without overlapping samples.

    """
    if len(insertion_stamps) < 2 or len(depth_stamps) == 0:
        return None
    inside = (depth_stamps >= insertion_stamps[0]) & (depth_stamps <= insertion_stamps[-1])
    if not inside.any():
        return None
    q = np.interp(depth_stamps[inside], insertion_stamps, insertion)
    return float(np.median(q - tip_depth[inside]))


def _as_array(values: Any, dtype: Any = np.float64) -> np.ndarray:
    return np.asarray(values, dtype=dtype).reshape(-1)


class NeedleRerunLogger:
    """Log a needle insertion's messages as plain values to a Rerun recording.

    Each message kind has a batch method (``log_<kind>_batch``, arrays, one `send_columns`
    per entity) and a single-message method (``add_<kind>``) that buffers until `flush`.
    Feed velocity before friction for the same stamps: the loops pair each friction sample
    with the velocity sample of the same stamp.
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        *,
        robot_rate: float = 50.0,
        needle_length: float = 0.2,
        rcm: Sequence[float] | None = None,
        tissue: TissueSlab | None = None,
        stamps_are_unix_time: bool | None = None,
        forward_kinematics: Callable[..., Any] | None = None,
    ) -> None:
        """Set up the logger and write the static entities.

        Args:
            recording: Recording to log to (any sink).
            robot_rate: Rate of the 3D robot view [Hz] (joint states are downsampled to it).
            needle_length: Needle length, hub to tip [m].
            rcm: RCM position in the world frame [m]; the origin by default.
            tissue: Tissue slab to draw; None estimates its surface from the first truth (or
                cutting) samples when joint states are known, and then draws it.
            stamps_are_unix_time: Stamp timeline as a timestamp (True) or a duration (False);
                None decides from the first stamp (>= 1e8 s means Unix time).
            forward_kinematics: ``f(q, needle_length=, rcm=) -> pose`` with ``.tip``, ``.base``
                and ``.direction``; ``needle_robot_sim.kinematics.forward_kinematics`` by
                default (imported on first use).

        """
        self.recording = recording
        self.robot_rate = float(robot_rate)
        self.needle_length = float(needle_length)
        self.rcm = np.zeros(3) if rcm is None else np.asarray(rcm, dtype=float)
        self._tissue = tissue
        self._tissue_logged = False
        self._unix = stamps_are_unix_time
        self._fk = forward_kinematics
        self._robot_bin = -math.inf
        self._last_force_z = 0.0
        self._wrench_hist: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
        self._joint_hist: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
        self._velocity_hist: tuple[np.ndarray, np.ndarray, np.ndarray] = (
            np.empty(0), np.empty(0), np.empty(0))
        self._last_phase: dict[str, int] = {}
        self._buffers: dict[str, list[tuple[Any, ...]]] = {}
        self.rows: dict[str, int] = {}
        recording.set_log_time_enabled(False)
        recording.set_log_tick_enabled(False)
        self._log_static()

    # -- static --------------------------------------------------------------------------------
    def _log_static(self) -> None:
        rec = self.recording
        rec.log('/robot', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log('/robot/rcm', rr.Points3D([self.rcm], radii=0.003, colors=[(255, 200, 0)],
                                          labels=['RCM']), static=True)
        rec.log('/robot/needle', rr.LineStrips3D.from_fields(radii=0.0008,
                                                             colors=[(220, 220, 230)]),
                static=True)
        rec.log('/robot/tip', rr.Points3D.from_fields(radii=0.0015, colors=[(214, 39, 40)]),
                static=True)
        rec.log('/robot/axial_force', rr.Arrows3D.from_fields(colors=[(255, 127, 14)]),
                static=True)
        for path in ENTITY_PATHS:
            if path.startswith(('/robot/', '/loops/', '/cutting_vs_depth/', '/events')):
                continue
            rec.log(path, self._series_style(path), static=True)
        loop_colors = {'estimate': (44, 160, 44), 'truth': (120, 120, 120)}
        for path in ('/loops/slow/estimate', '/loops/slow/truth', '/loops/fast/estimate',
                     '/loops/fast/truth', '/cutting_vs_depth/estimate', '/cutting_vs_depth/truth'):
            kind = path.rsplit('/', 1)[1]
            color = (214, 39, 40) if path.startswith('/cutting') and kind == 'estimate' else (
                loop_colors[kind])
            rec.log(path, rr.Points2D.from_fields(radii=0.3 if kind == 'truth' else 0.4,
                                                  colors=[color]), static=True)
        if self._tissue is not None:
            self._log_tissue(self._tissue)

    def _series_style(self, path: str) -> Any:
        if path == '/forces/punctures':
            return rr.SeriesPoints(markers='cross', marker_sizes=8.0, names='puncture',
                                   colors=[(0, 0, 0)])
        if path in ('/wrench/force', '/wrench/torque'):
            return rr.SeriesLines(names=['x', 'y', 'z'],
                                  colors=[(214, 39, 40), (44, 160, 44), (31, 119, 180)])
        leaf = path.rsplit('/', 1)[1]
        truth = '/truth' in path
        name = f'{leaf} (true)' if truth else (f'{leaf} (est.)' if '/estimate' in path else leaf)
        if path.startswith('/phase'):
            name += ': ' + ' '.join(f'{i}={n}' for i, n in enumerate(PHASE_NAMES))
        if path.startswith('/joints/'):
            name = leaf
        color = _COLORS.get(leaf)
        if color is not None and truth:
            color = tuple(int(255 - (255 - c) * _TRUTH_DIM) for c in color)
        return rr.SeriesLines(names=name, widths=1.0 if truth else 1.5,
                              colors=None if color is None else [color])

    def _log_tissue(self, slab: TissueSlab) -> None:
        top = self.rcm[2] - slab.surface_offset
        self.recording.log(
            '/robot/tissue',
            rr.Boxes3D(centers=[(self.rcm[0], self.rcm[1], top - slab.thickness / 2)],
                       sizes=[(slab.width, slab.width, slab.thickness)],
                       colors=[(230, 150, 150, 90)], fill_mode='solid', labels=['tissue']),
            static=True,
        )
        self._tissue = slab
        self._tissue_logged = True

    # -- helpers -------------------------------------------------------------------------------
    def _indexes(self, stamps: np.ndarray, log_times_ns: np.ndarray | None) -> list[Any]:
        if self._unix is None:
            self._unix = bool(len(stamps) and stamps[0] >= 1e8)
        key = 'timestamp' if self._unix else 'duration'
        indexes: list[Any] = [rr.TimeColumn(STAMP_TIMELINE, **{key: stamps})]
        if log_times_ns is not None:
            ns = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
            indexes.append(rr.TimeColumn(LOG_TIMELINE, timestamp=ns.astype('datetime64[ns]')))
        return indexes

    def _send(self, path: str, indexes: list[Any], columns: Any, n: int) -> None:
        self.recording.send_columns(path, indexes=indexes, columns=columns)
        self.rows[path] = self.rows.get(path, 0) + n

    def _scalars(self, path: str, indexes: list[Any], values: np.ndarray) -> None:
        n = values.shape[0]
        if n == 0:
            return
        cols = rr.Scalars.columns(scalars=values)
        if values.ndim == 2:
            cols = cols.partition([values.shape[1]] * n)
        self._send(path, indexes, cols, n)

    def _select(self, stamps: np.ndarray, log_ns: np.ndarray | None,
                mask: np.ndarray) -> list[Any]:
        return self._indexes(stamps[mask], None if log_ns is None else log_ns[mask])

    def _events(self, source: str, stamps: np.ndarray, log_ns: np.ndarray | None,
                phase: np.ndarray, punctures: np.ndarray | None, label: str) -> None:
        if len(phase) == 0:
            return
        previous = self._last_phase.get(source, -1)
        change = np.flatnonzero(np.diff(phase, prepend=previous) != 0)
        self._last_phase[source] = int(phase[-1])
        rows: list[tuple[int, str, str]] = []
        for i in change:
            name = PHASE_NAMES[phase[i]] if 0 <= phase[i] < len(PHASE_NAMES) else str(phase[i])
            rows.append((int(i), f'{label} phase -> {name}', 'INFO'))
        if punctures is not None:
            for i in np.flatnonzero(punctures):
                rows.append((int(i), f'{label} puncture detected', 'WARN'))
        if not rows:
            return
        rows.sort(key=lambda r: r[0])
        idx = np.array([r[0] for r in rows])
        indexes = self._indexes(stamps[idx], None if log_ns is None else log_ns[idx])
        self._send('/events', indexes,
                   rr.TextLog.columns(text=[r[1] for r in rows], level=[r[2] for r in rows]),
                   len(rows))

    def _points2d(self, path: str, indexes: list[Any], x: np.ndarray, force: np.ndarray) -> None:
        if len(x) == 0:
            return
        self._send(path, indexes,
                   rr.Points2D.columns(positions=np.column_stack((x * _MM, -force))), len(x))

    def _maybe_tissue(self, stamps: np.ndarray, tip_depth: np.ndarray) -> None:
        if self._tissue_logged:
            return
        js, q = self._joint_hist
        offset = estimate_surface_offset(js, q, stamps, tip_depth)
        if offset is not None:
            self._log_tissue(TissueSlab(surface_offset=offset))

    # -- batches -------------------------------------------------------------------------------
    def log_joint_states_batch(
        self, stamps: Any, positions: Any, *, log_times_ns: Any | None = None
    ) -> None:
        """Log joint states: per-joint series and the downsampled 3D robot.

        Args:
            stamps: header stamps [s], shape (N,).
            positions: joint positions in JOINT_NAMES order, shape (N, 5) (rad, rad, m, rad, m).
            log_times_ns: log times [ns since the Unix epoch], shape (N,), or None.

        """
        t = _as_array(stamps)
        q = np.asarray(positions, dtype=np.float64).reshape(len(t), len(_JOINTS))
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        if len(t) == 0:
            return
        indexes = self._indexes(t, log_ns)
        for j, path in enumerate(JOINT_ENTITY_PATHS):
            self._scalars(path, indexes, q[:, j])
        keep = max(0, len(self._joint_hist[0]) + len(t) - 20000)
        self._joint_hist = (np.concatenate((self._joint_hist[0], t))[keep:],
                            np.concatenate((self._joint_hist[1], q[:, _INSERTION]))[keep:])
        # Downsample: the first sample in each 1/robot_rate bin of the stamp.
        bins = np.floor(t * self.robot_rate)
        first = np.flatnonzero(np.diff(bins, prepend=self._robot_bin) > 0)
        self._robot_bin = float(bins[-1]) if len(first) == 0 else max(self._robot_bin,
                                                                      float(bins[-1]))
        if len(first) == 0:
            return
        fk = self._forward_kinematics()
        tips = np.empty((len(first), 3))
        bases = np.empty((len(first), 3))
        dirs = np.empty((len(first), 3))
        for k, i in enumerate(first):
            pose = fk(q[i], needle_length=self.needle_length, rcm=self.rcm)
            tips[k], bases[k], dirs[k] = pose.tip, pose.base, pose.direction
        sub = self._select(t, log_ns, first)
        n = len(first)
        self._send('/robot/needle', sub,
                   rr.LineStrips3D.columns(strips=np.stack((bases, tips), axis=1)), n)
        self._send('/robot/tip', sub, rr.Points3D.columns(positions=tips), n)
        force_z = self._force_at(t[first])
        self._send('/robot/axial_force', sub,
                   rr.Arrows3D.columns(origins=tips, vectors=dirs * (0.01 * force_z)[:, None]), n)

    def _forward_kinematics(self) -> Callable[..., Any]:
        if self._fk is None:
            from needle_robot_sim.kinematics import forward_kinematics

            self._fk = forward_kinematics
        return self._fk

    def warm_up(self) -> None:
        """Import and run the forward kinematics once (numba loads its compiled code)."""
        self._forward_kinematics()(np.zeros(len(_JOINTS)), needle_length=self.needle_length,
                                   rcm=self.rcm)

    def _force_at(self, stamps: np.ndarray) -> np.ndarray:
        ws, fz = self._wrench_hist
        if len(ws) == 0:
            return np.full(len(stamps), self._last_force_z)
        i = np.clip(np.searchsorted(ws, stamps, side='right') - 1, 0, len(ws) - 1)
        return fz[i]

    def log_wrench_batch(
        self, stamps: Any, force: Any, torque: Any, *, log_times_ns: Any | None = None
    ) -> None:
        """Log wrench samples.

        Args:
            stamps: header stamps [s], shape (N,).
            force: forces [N], shape (N, 3); ``force.z`` is the axial push along +s.
            torque: torques [N m], shape (N, 3).
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        f = np.asarray(force, dtype=np.float64).reshape(len(t), 3)
        tq = np.asarray(torque, dtype=np.float64).reshape(len(t), 3)
        indexes = self._indexes(t, None if log_times_ns is None else _as_array(log_times_ns,
                                                                                np.int64))
        self._scalars('/wrench/force', indexes, f)
        self._scalars('/wrench/torque', indexes, tq)
        self._scalars('/forces/measured', indexes, f[:, 2])
        keep = max(0, len(self._wrench_hist[0]) + len(t) - 20000)
        self._wrench_hist = (np.concatenate((self._wrench_hist[0], t))[keep:],
                             np.concatenate((self._wrench_hist[1], f[:, 2]))[keep:])
        self._last_force_z = float(f[-1, 2])

    def log_velocity_batch(
        self,
        stamps: Any,
        *,
        position: Any,
        velocity_fast: Any,
        velocity_slow: Any,
        acceleration: Any,
        log_times_ns: Any | None = None,
    ) -> None:
        """Log velocity observer estimates (needle_msgs/VelocityEstimate fields).

        Args:
            stamps: header stamps [s].
            position: insertion position [m].
            velocity_fast: fast observer velocity v_f [m/s].
            velocity_slow: slow observer velocity v_s [m/s].
            acceleration: acceleration estimate [m/s^2].
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        vf, vs = _as_array(velocity_fast), _as_array(velocity_slow)
        indexes = self._indexes(t, None if log_times_ns is None else _as_array(log_times_ns,
                                                                                np.int64))
        self._scalars('/velocity/fast', indexes, vf)
        self._scalars('/velocity/slow', indexes, vs)
        self._scalars('/acceleration/estimate', indexes, _as_array(acceleration))
        self._scalars('/position/insertion', indexes, _as_array(position))
        h = self._velocity_hist
        self._velocity_hist = (np.concatenate((h[0], t)), np.concatenate((h[1], vf)),
                               np.concatenate((h[2], vs)))

    def log_friction_batch(
        self,
        stamps: Any,
        *,
        force: Any,
        bristle_state: Any,
        contact_length: Any,
        normal_load: Any,
        relative_velocity: Any,
        log_times_ns: Any | None = None,
    ) -> None:
        """Log friction estimates (needle_msgs/FrictionEstimate fields) and the loops.

        Args:
            stamps: header stamps [s] (the velocity samples').
            force: friction force F_f [N].
            bristle_state: mean bristle deflection [m].
            contact_length: contact length [m].
            normal_load: normalised normal load [-].
            relative_velocity: relative velocity driving the model [m/s].
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        f = _as_array(force)
        indexes = self._indexes(t, log_ns)
        self._scalars('/friction/force', indexes, f)
        self._scalars('/friction/bristle_state', indexes, _as_array(bristle_state))
        self._scalars('/friction/normal_load', indexes, _as_array(normal_load))
        self._scalars('/friction/relative_velocity', indexes, _as_array(relative_velocity))
        self._scalars('/contact_length/estimate', indexes, _as_array(contact_length))
        # Pair with the velocity sample of the same stamp (friction is per velocity sample).
        vt, vf, vs = self._velocity_hist
        if len(vt):
            order = np.argsort(vt, kind='stable')
            vt, vf, vs = vt[order], vf[order], vs[order]
            i = np.clip(np.searchsorted(vt, t), 0, len(vt) - 1)
            match = np.abs(vt[i] - t) <= 1e-6
            if match.any():
                sub = self._select(t, log_ns, match)
                self._points2d('/loops/slow/estimate', sub, vs[i[match]], f[match])
                self._points2d('/loops/fast/estimate', sub, vf[i[match]], f[match])
            keep = max(0, len(vt) - 5000)
            self._velocity_hist = (vt[keep:], vf[keep:], vs[keep:])

    def log_cutting_batch(
        self,
        stamps: Any,
        *,
        cutting_force: Any,
        interaction_force: Any,
        inertial_force: Any,
        friction_force: Any,
        phase: Any,
        tip_depth: Any,
        puncture_detected: Any | None = None,
        log_times_ns: Any | None = None,
    ) -> None:
        """Log cutting-force estimates (needle_msgs/CuttingForce fields).

        Args:
            stamps: header stamps [s] (the wrench samples').
            cutting_force: tip cutting force F_c [N].
            interaction_force: interaction force F_int [N].
            inertial_force: inertial force m*a [N].
            friction_force: friction force used [N].
            phase: PHASE_* values.
            tip_depth: estimated tip depth [m].
            puncture_detected: booleans, True where a puncture was detected; None for none.
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        indexes = self._indexes(t, log_ns)
        fc, fint = _as_array(cutting_force), _as_array(interaction_force)
        depth = _as_array(tip_depth)
        ph = _as_array(phase, np.int64)
        self._scalars('/forces/estimate/interaction', indexes, fint)
        self._scalars('/forces/estimate/friction', indexes, _as_array(friction_force))
        self._scalars('/forces/estimate/cutting', indexes, fc)
        self._scalars('/forces/estimate/inertial', indexes, _as_array(inertial_force))
        self._scalars('/tip_depth/estimate', indexes, depth)
        self._scalars('/phase/estimate', indexes, ph.astype(np.float64))
        self._points2d('/cutting_vs_depth/estimate', indexes, depth, fc)
        punct = None if puncture_detected is None else _as_array(puncture_detected, bool)
        if punct is not None and punct.any():
            self._scalars('/forces/punctures', self._select(t, log_ns, punct),
                          fint[punct])
        self._events('estimate', t, log_ns, ph, punct, 'estimated')
        if self._tissue is None:
            self._maybe_tissue(t, depth)

    def log_truth_batch(
        self,
        stamps: Any,
        *,
        tip_depth: Any,
        needle_velocity: Any,
        needle_acceleration: Any,
        relative_velocity: Any,
        contact_length: Any,
        friction_force: Any,
        cutting_force: Any,
        puncture_force: Any,
        interaction_force: Any,
        inertial_force: Any,
        phase: Any,
        log_times_ns: Any | None = None,
    ) -> None:
        """Log simulation ground truth (needle_msgs/InsertionTruth fields).

        Args:
            stamps: header stamps [s] (the wrench samples').
            tip_depth: tip depth [m].
            needle_velocity: needle velocity [m/s].
            needle_acceleration: needle acceleration [m/s^2].
            relative_velocity: needle-tissue relative velocity [m/s].
            contact_length: contact length [m].
            friction_force: friction [N].
            cutting_force: cutting force [N].
            puncture_force: puncture (deformation) force [N].
            interaction_force: interaction force [N].
            inertial_force: inertial force [N].
            phase: PHASE_* values.
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        indexes = self._indexes(t, log_ns)
        ff, fc, depth = _as_array(friction_force), _as_array(cutting_force), _as_array(tip_depth)
        vn, vr = _as_array(needle_velocity), _as_array(relative_velocity)
        ph = _as_array(phase, np.int64)
        self._scalars('/forces/truth/interaction', indexes, _as_array(interaction_force))
        self._scalars('/forces/truth/friction', indexes, ff)
        self._scalars('/forces/truth/cutting', indexes, fc)
        self._scalars('/forces/truth/inertial', indexes, _as_array(inertial_force))
        self._scalars('/forces/truth/puncture', indexes, _as_array(puncture_force))
        self._scalars('/velocity/truth/needle', indexes, vn)
        self._scalars('/velocity/truth/relative', indexes, vr)
        self._scalars('/acceleration/truth', indexes, _as_array(needle_acceleration))
        self._scalars('/contact_length/truth', indexes, _as_array(contact_length))
        self._scalars('/tip_depth/truth', indexes, depth)
        self._scalars('/phase/truth', indexes, ph.astype(np.float64))
        self._points2d('/loops/slow/truth', indexes, vr, ff)
        self._points2d('/loops/fast/truth', indexes, vn, ff)
        self._points2d('/cutting_vs_depth/truth', indexes, depth, fc)
        self._events('truth', t, log_ns, ph, None, 'true')
        self._maybe_tissue(t, depth)

    # -- single messages (live) ----------------------------------------------------------------
    def _add(self, kind: str, row: tuple[Any, ...]) -> None:
        self._buffers.setdefault(kind, []).append(row)

    def add_joint_state(self, stamp: float, positions: Sequence[float], *,
                        log_time_ns: int | None = None) -> None:
        """Buffer one joint state (stamp [s], JOINT_NAMES-order positions); see `flush`."""
        self._add('joint_states', (stamp, log_time_ns, tuple(positions)))

    def add_wrench(self, stamp: float, force: Sequence[float], torque: Sequence[float], *,
                   log_time_ns: int | None = None) -> None:
        """Buffer one wrench sample (stamp [s], force [N] xyz, torque [N m] xyz)."""
        self._add('wrench', (stamp, log_time_ns, tuple(force), tuple(torque)))

    def add_velocity(self, stamp: float, *, log_time_ns: int | None = None,
                     **fields: float) -> None:
        """Buffer one velocity estimate (fields as in `log_velocity_batch`)."""
        self._add('velocity', (stamp, log_time_ns, fields))

    def add_friction(self, stamp: float, *, log_time_ns: int | None = None,
                     **fields: float) -> None:
        """Buffer one friction estimate (fields as in `log_friction_batch`)."""
        self._add('friction', (stamp, log_time_ns, fields))

    def add_cutting(self, stamp: float, *, log_time_ns: int | None = None,
                    **fields: float) -> None:
        """Buffer one cutting-force estimate (fields as in `log_cutting_batch`)."""
        self._add('cutting_force', (stamp, log_time_ns, fields))

    def add_truth(self, stamp: float, *, log_time_ns: int | None = None,
                  **fields: float) -> None:
        """Buffer one truth sample (fields as in `log_truth_batch`)."""
        self._add('truth', (stamp, log_time_ns, fields))

    def flush(self) -> None:
        """Send everything buffered by the ``add_*`` methods as column batches."""
        buffers, self._buffers = self._buffers, {}

        def times(rows: list[tuple[Any, ...]]) -> tuple[np.ndarray, np.ndarray | None]:
            stamps = np.array([r[0] for r in rows], dtype=np.float64)
            if any(r[1] is None for r in rows):
                return stamps, None
            return stamps, np.array([r[1] for r in rows], dtype=np.int64)

        def fields(rows: list[tuple[Any, ...]]) -> dict[str, list[Any]]:
            keys = rows[0][2].keys()
            return {k: [r[2][k] for r in rows] for k in keys}

        # Order matters: wrench before the robot (axial arrow), velocity before friction.
        if rows := buffers.get('wrench'):
            t, ns = times(rows)
            self.log_wrench_batch(t, [r[2] for r in rows], [r[3] for r in rows],
                                  log_times_ns=ns)
        if rows := buffers.get('joint_states'):
            t, ns = times(rows)
            self.log_joint_states_batch(t, [r[2] for r in rows], log_times_ns=ns)
        for kind, method in (('velocity', self.log_velocity_batch),
                             ('friction', self.log_friction_batch),
                             ('cutting_force', self.log_cutting_batch),
                             ('truth', self.log_truth_batch)):
            if rows := buffers.get(kind):
                t, ns = times(rows)
                method(t, log_times_ns=ns, **fields(rows))

    def pending(self) -> int:
        """Messages buffered and not yet flushed."""
        return sum(len(rows) for rows in self._buffers.values())


def build_blueprint(*, missing: Sequence[str] = ()) -> rrb.Blueprint:
    """Lay out the needle views.

    Args:
        missing: Sources (keys of `SOURCE_ENTITIES`) known to be absent; views that would be
            empty without them are left out.

    Returns:
        The blueprint: forces, velocities, friction state and phase on the left; the 3D robot,
        the friction-velocity loops (002 Figs. 6-8, 001 Fig. 3) and cutting force against depth
        (004 Fig. 8) on the right.

    """
    absent = set(missing)
    accumulate = [
        rrb.VisibleTimeRange(timeline, start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative())
        for timeline in (STAMP_TIMELINE, LOG_TIMELINE)
    ]
    forces = rrb.TimeSeriesView(name='Axial forces [N]', origin='/forces')
    wrench = rrb.TimeSeriesView(name='Wrench', contents=['/wrench/**'])
    velocity = rrb.TimeSeriesView(name='Velocities [m/s]', origin='/velocity')
    accel = rrb.TimeSeriesView(name='Acceleration [m/s^2]', origin='/acceleration')
    bristle = rrb.TimeSeriesView(name='Bristle state [m]', contents=['/friction/bristle_state'])
    friction = rrb.TimeSeriesView(name='Friction model', contents=[
        '/friction/force', '/friction/normal_load', '/friction/relative_velocity'])
    contact = rrb.TimeSeriesView(name='Contact length [m]', origin='/contact_length')
    depth = rrb.TimeSeriesView(name='Tip depth [m]', origin='/tip_depth')
    joints = rrb.TimeSeriesView(name='Joints', contents=['/joints/**', '/position/**'])
    phase = rrb.TimeSeriesView(name='Phase', origin='/phase')
    events = rrb.TextLogView(name='Events', origin='/events')
    robot = rrb.Spatial3DView(name='Robot (RCM, needle, tissue)', origin='/robot')
    loop_slow = rrb.Spatial2DView(name='Friction [N, up] vs v_s [mm/s]', origin='/loops/slow',
                                  time_ranges=accumulate)
    loop_fast = rrb.Spatial2DView(name='Friction [N, up] vs v_f [mm/s]', origin='/loops/fast',
                                  time_ranges=accumulate)
    cut = rrb.Spatial2DView(name='Cutting force [N, up] vs tip depth [mm]',
                            origin='/cutting_vs_depth', time_ranges=accumulate)
    left_bottom = [v for v, src in ((bristle, 'friction'), (contact, None), (depth, None),
                                    (friction, 'friction'), (joints, 'joint_states'))
                   if src not in absent]
    right = [robot] if 'joint_states' not in absent else []
    right.append(rrb.Horizontal(loop_slow, loop_fast))
    right.append(cut)
    layout = rrb.Horizontal(
        rrb.Vertical(
            rrb.Tabs(forces, wrench),
            rrb.Tabs(velocity, accel),
            rrb.Tabs(*left_bottom),
            rrb.Horizontal(phase, events),
        ),
        rrb.Vertical(*right),
    )
    return rrb.Blueprint(layout, collapse_panels=False)


def missing_sources(present: Mapping[str, bool]) -> list[str]:
    """Return the sources (keys of `SOURCE_ENTITIES`) whose flag in ``present`` is False."""
    return [name for name in SOURCE_ENTITIES if not present.get(name, False)]


def synthetic_run(
    duration: float = 10.0,
    *,
    joint_rate: float = 1000.0,
    wrench_rate: float = 200.0,
    surface_offset: float = 0.01,
    start: float = 0.0,
) -> dict[str, dict[str, np.ndarray]]:
    """Make a plausible insertion as plain arrays, for tests, benchmarks and demos.

    The needle advances at 5 mm/s (sinusoidally modulated) from the RCM, enters tissue at
    ``surface_offset``, punctures once, and retracts over the last fifth. Values are shaped like
    the contract's messages, not physically exact.

    Args:
        duration: Run length [s].
        joint_rate: Joint state / velocity / friction rate [Hz].
        wrench_rate: Wrench / cutting / truth rate [Hz].
        surface_offset: RCM -> tissue surface along the needle [m].
        start: First stamp [s] (e.g. a Unix time to test timestamp timelines).

    Returns:
        ``{source: {field: array}}`` with the keys of `SOURCE_ENTITIES`, each with ``stamps``
        [s] and ``log_times_ns`` plus the fields of the matching ``log_*_batch`` method.

    """
    def insertion(t: np.ndarray) -> np.ndarray:
        t_back = 0.8 * duration
        forward = 5e-3 * t + 1e-3 * np.sin(2 * np.pi * 0.5 * t)
        peak = 5e-3 * t_back + 1e-3 * np.sin(2 * np.pi * 0.5 * t_back)
        return np.where(t < t_back, forward, peak - 5e-3 * (t - t_back))

    def log_ns(t: np.ndarray) -> np.ndarray:
        return ((start + t + 2e-4) * 1e9).astype(np.int64)

    tj = np.arange(int(round(duration * joint_rate))) / joint_rate
    tw = np.arange(int(round(duration * wrench_rate))) / wrench_rate
    q = insertion(tj)
    v = np.gradient(q, tj)
    a = np.gradient(v, tj)
    positions = np.zeros((len(tj), len(_JOINTS)))
    positions[:, 0] = 0.05 * np.sin(2 * np.pi * 0.1 * tj)
    positions[:, 1] = 0.1
    positions[:, _INSERTION] = q
    positions[:, 3] = 0.5 * tj
    depth_j = q - surface_offset
    contact_j = np.clip(depth_j, 0.0, None)
    vs = 0.8 * v
    friction = np.tanh(vs / 1e-3) * (0.2 + 10.0 * contact_j)
    qw = insertion(tw)
    vw = np.interp(tw, tj, v)
    aw = np.interp(tw, tj, a)
    depth_w = qw - surface_offset
    contact_w = np.clip(depth_w, 0.0, None)
    fric_w = np.interp(tw, tj, friction)
    max_depth = np.maximum.accumulate(depth_w)
    cutting = np.where((depth_w > 0) & (depth_w >= max_depth) & (vw > 0), 0.6, 0.0)
    puncture = np.where((depth_w > -2e-3) & (depth_w < 0) & (vw > 0), 200.0 * (depth_w + 2e-3),
                        0.0)
    interaction = fric_w + cutting + puncture
    inertial = 0.05 * aw
    phase = np.select(
        [vw < 0, depth_w < -2e-3, depth_w < 0, cutting > 0],
        [4, 0, 1, 2], default=3).astype(np.int64)
    punct = np.zeros(len(tw), dtype=bool)
    entry = np.flatnonzero(np.diff((depth_w >= 0).astype(int)) > 0)
    punct[entry + 1] = True
    rng = np.random.default_rng(0)
    force = np.zeros((len(tw), 3))
    force[:, 2] = interaction + inertial + rng.normal(0.0, 0.01, len(tw))
    return {
        'joint_states': {'stamps': start + tj, 'log_times_ns': log_ns(tj),
                         'positions': positions},
        'wrench': {'stamps': start + tw, 'log_times_ns': log_ns(tw), 'force': force,
                   'torque': np.zeros((len(tw), 3))},
        'velocity': {'stamps': start + tj, 'log_times_ns': log_ns(tj), 'position': q,
                     'velocity_fast': v, 'velocity_slow': vs, 'acceleration': a},
        'friction': {'stamps': start + tj, 'log_times_ns': log_ns(tj), 'force': friction,
                     'bristle_state': 1e-5 * np.tanh(vs / 1e-3), 'contact_length': contact_j,
                     'normal_load': 1.0 + contact_j / 0.076, 'relative_velocity': vs},
        'cutting_force': {'stamps': start + tw, 'log_times_ns': log_ns(tw),
                          'cutting_force': cutting, 'interaction_force': interaction,
                          'inertial_force': inertial, 'friction_force': fric_w, 'phase': phase,
                          'tip_depth': depth_w, 'puncture_detected': punct},
        'sim/truth': {'stamps': start + tw, 'log_times_ns': log_ns(tw), 'tip_depth': depth_w,
                      'needle_velocity': vw, 'needle_acceleration': aw,
                      'relative_velocity': 0.8 * vw, 'contact_length': contact_w,
                      'friction_force': fric_w, 'cutting_force': cutting,
                      'puncture_force': puncture, 'interaction_force': interaction,
                      'inertial_force': inertial, 'phase': phase},
    }


def log_run(logger: NeedleRerunLogger, run: Mapping[str, Mapping[str, np.ndarray]]) -> None:
    """Log a whole run (as `synthetic_run` returns, any subset of sources) in column batches."""
    methods: dict[str, Callable[..., None]] = {
        'wrench': logger.log_wrench_batch,
        'joint_states': logger.log_joint_states_batch,
        'velocity': logger.log_velocity_batch,
        'friction': logger.log_friction_batch,
        'cutting_force': logger.log_cutting_batch,
        'sim/truth': logger.log_truth_batch,
    }
    for source, method in methods.items():  # wrench before robot, velocity before friction
        if source in run:
            fields = dict(run[source])
            stamps = fields.pop('stamps')
            method(stamps, **fields)
