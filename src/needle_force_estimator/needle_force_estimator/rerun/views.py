"""Rerun recording of a needle insertion: time series, x-y plots, events, the 3D robot.

Pure core (no rclpy): the ``rerun_view`` tool feeds `NeedleRerunLogger` plain arrays, from live
topics or from a bag, and everything goes through column batches
(`rerun.RecordingStream.send_columns`, one per entity and batch). The views that show it are laid
out by `.blueprint.build_blueprint`.

Timelines (`STAMP_TIMELINE`, `LOG_TIMELINE`): the message ``header.stamp`` (a duration from zero
for simulated time, a timestamp when the stamps are Unix time) and the log time (bag record time,
or reception time live). Rerun's own automatic ``log_time``/``log_tick`` are turned off on the
recording so that ``log_time`` is only ours.

Every entity path the logger writes is listed, with its meaning and unit, in `ENTITY_PATHS`
(time-indexed) and `STATIC_ENTITY_PATHS`. One visual language throughout (`.style`): estimates
in colour, the simulator's truth in light grey, the measured force in orange, detected punctures
as magenta crosses; the x-y plots (`.plots`) draw their own axes with units. The column
plumbing is `.columns`, the tissue slab `.tissue`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import rerun as rr

from needle_common.robot_geometry import INSERTION, JOINT_NAMES
from needle_force_estimator.control.insertion import StopReason
from needle_force_estimator.rerun.columns import RecordingColumns
from needle_force_estimator.rerun.entities import (
    ENTITY_PATHS,
    JOINT_ENTITY_PATHS,
    PLOTS,
)
from needle_force_estimator.rerun.plots import PlotFrame
from needle_force_estimator.rerun.robot import load_forward_kinematics, robot_drawing
from needle_force_estimator.rerun.style import (
    ARROW_SCALE,
    COLORS,
    MEASURED_COLOR,
    MM,
    TRUTH_COLOR,
    series_style,
)
from needle_force_estimator.rerun.tissue import TissueSlab, estimate_surface_offset

__all__ = ['NeedleRerunLogger', 'log_run']


def _as_array(values: Any, dtype: Any = np.float64) -> np.ndarray:
    return np.asarray(values, dtype=dtype).reshape(-1)


class NeedleRerunLogger(RecordingColumns):
    """Log a needle insertion's messages as plain arrays to a Rerun recording.

    Each message kind has a batch method (``log_<kind>_batch``: arrays, one `send_columns` per
    entity). Within a batch of several kinds, log the wrench before the joint states (the 3D
    force arrow) and the velocity before the friction (the loops pair each friction sample with
    the velocity sample of the same stamp).
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        *,
        robot_rate: float = 50.0,
        needle_length: float = 0.2,
        rcm: Any | None = None,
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
                and ``.direction``; ``needle_common.robot_geometry.needle_axis`` by default.

        """
        self.recording = recording
        self.robot_rate = float(robot_rate)
        self.needle_length = float(needle_length)
        self.rcm = np.zeros(3) if rcm is None else np.asarray(rcm, dtype=float)
        self._tissue = tissue
        self._tissue_logged = False
        self._unix = stamps_are_unix_time
        self._fk = forward_kinematics if forward_kinematics is not None else (
            load_forward_kinematics())
        self._robot_bin = -math.inf
        self._last_force_z = 0.0
        self._wrench_hist: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
        self._joint_hist: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
        self._velocity_hist: tuple[np.ndarray, np.ndarray, np.ndarray] = (
            np.empty(0), np.empty(0), np.empty(0))
        # friction samples (stamp, log time or -1, force) not yet paired with their velocity
        self._friction_pending: tuple[np.ndarray, np.ndarray, np.ndarray] = (
            np.empty(0), np.empty(0, np.int64), np.empty(0))
        self._last_phase: dict[str, int] = {}
        self._frames: dict[str, PlotFrame] = {}
        self.set_plot_ranges()
        self.rows: dict[str, int] = {}
        recording.set_log_time_enabled(False)
        recording.set_log_tick_enabled(False)
        self._log_static()

    @property
    def robot_available(self) -> bool:
        """Whether there are forward kinematics for the 3D robot (always, by default)."""
        return self._fk is not None

    def set_plot_ranges(self, *, velocity: float = 0.005, friction: float = 0.5,
                        depth: float = 0.01, cutting: float = 1.0) -> None:
        """Lay out the x-y plots' axes for data up to these magnitudes (they grow beyond).

        Call before logging (a bag reader that knows its data); the live defaults are small
        and grow with the run.

        Args:
            velocity: largest |velocity| on the loops' x axes [m/s].
            friction: largest |friction| on the loops' y axes [N].
            depth: largest tip depth on the cutting plot's x axis [m].
            cutting: largest cutting force on its y axis [N].

        """
        for plot in ('/loops/slow', '/loops/fast'):
            x, y = PLOTS[plot]
            v = abs(velocity) * MM
            self._frames[plot] = PlotFrame(x, y, (-v, v), (-abs(friction), abs(friction)),
                                           symmetric=True)
        x, y = PLOTS['/cutting_vs_depth']
        self._frames['/cutting_vs_depth'] = PlotFrame(x, y, (0.0, abs(depth) * MM),
                                                      (min(0.0, -0.1 * abs(cutting)),
                                                       abs(cutting)))
        self._frame_versions: dict[str, int] = {}
        if hasattr(self, 'rows'):
            for plot in PLOTS:
                self._log_axes(plot)

    # -- static --------------------------------------------------------------------------------
    def _log_static(self) -> None:
        rec = self.recording
        rec.log('/robot', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log('/robot/rcm', rr.Points3D([self.rcm], radii=0.006, colors=[(255, 200, 0)],
                                          labels=['RCM'], show_labels=True), static=True)
        rec.log('/robot/needle', rr.LineStrips3D.from_fields(radii=0.0015,
                                                             colors=[(235, 235, 245)]),
                static=True)
        rec.log('/robot/tip', rr.Points3D.from_fields(radii=0.006, colors=[(255, 40, 40)]),
                static=True)
        rec.log('/robot/links', rr.LineStrips3D.from_fields(radii=0.004,
                                                            colors=[(120, 140, 170)]),
                static=True)
        rec.log('/robot/rail', rr.LineStrips3D.from_fields(radii=0.003, colors=[(90, 90, 100)]),
                static=True)
        rec.log('/robot/carriage', rr.LineStrips3D.from_fields(radii=0.008,
                                                               colors=[(70, 150, 255)]),
                static=True)
        rec.log('/robot/joints', rr.Points3D.from_fields(radii=0.007, colors=[(210, 210, 220)]),
                static=True)
        rec.log('/robot/axial_force', rr.Arrows3D.from_fields(radii=0.003,
                                                              colors=[MEASURED_COLOR],
                                                              show_labels=True),
                static=True)
        for path in ENTITY_PATHS:
            if path.startswith(('/robot/', '/loops/', '/cutting_vs_depth/', '/events',
                                '/phase_state/')):
                continue
            rec.log(path, series_style(path), static=True)
        for plot in PLOTS:
            estimate_color = COLORS['cutting' if plot.startswith('/cutting') else 'friction']
            rec.log(f'{plot}/estimate', rr.Points2D.from_fields(
                radii=rr.Radius.ui_points(1.5), colors=[estimate_color], draw_order=20.0),
                static=True)
            rec.log(f'{plot}/truth', rr.Points2D.from_fields(
                radii=rr.Radius.ui_points(1.0), colors=[TRUTH_COLOR], draw_order=10.0),
                static=True)
            self._log_axes(plot)
        if self._tissue is not None:
            self._log_tissue(self._tissue)

    def _log_tissue(self, slab: TissueSlab) -> None:
        top = self.rcm[2] - slab.surface_offset
        self.recording.log(
            '/robot/tissue',
            rr.Boxes3D(centers=[(self.rcm[0], self.rcm[1], top - slab.thickness / 2)],
                       sizes=[(slab.width, slab.width, slab.thickness)],
                       colors=[(230, 150, 150, 50)], fill_mode='solid'),
            static=True,
        )
        self._tissue = slab
        self._tissue_logged = True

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
        q = np.asarray(positions, dtype=np.float64).reshape(len(t), len(JOINT_NAMES))
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        if len(t) == 0:
            return
        indexes = self._indexes(t, log_ns)
        for j, path in enumerate(JOINT_ENTITY_PATHS):
            self._scalars(path, indexes, q[:, j])
        keep = max(0, len(self._joint_hist[0]) + len(t) - 20000)
        self._joint_hist = (np.concatenate((self._joint_hist[0], t))[keep:],
                            np.concatenate((self._joint_hist[1], q[:, INSERTION]))[keep:])
        # Downsample: the first sample in each 1/robot_rate bin of the stamp.
        bins = np.floor(t * self.robot_rate)
        first = np.flatnonzero(np.diff(bins, prepend=self._robot_bin) > 0)
        self._robot_bin = float(bins[-1]) if len(first) == 0 else max(self._robot_bin,
                                                                      float(bins[-1]))
        if len(first) == 0 or self._fk is None:
            return
        n = len(first)
        tips, bases, dirs = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        for k, i in enumerate(first):
            pose = self._fk(q[i], needle_length=self.needle_length, rcm=self.rcm)
            tips[k], bases[k], dirs[k] = pose.tip, pose.base, pose.direction
        drawing = robot_drawing(q[first, 0], dirs, bases, self.rcm)
        sub = self._select(t, log_ns, first)
        self._send('/robot/needle', sub,
                   rr.LineStrips3D.columns(strips=np.stack((bases, tips), axis=1)), n)
        self._send('/robot/tip', sub, rr.Points3D.columns(positions=tips), n)
        segments = drawing.links.shape[1]
        self._send('/robot/links', sub, rr.LineStrips3D.columns(
            strips=drawing.links.reshape(-1, 2, 3)).partition([segments] * n), n)
        self._send('/robot/rail', sub, rr.LineStrips3D.columns(strips=drawing.rail), n)
        self._send('/robot/carriage', sub, rr.LineStrips3D.columns(strips=drawing.carriage), n)
        points = drawing.joints.shape[1]
        self._send('/robot/joints', sub, rr.Points3D.columns(
            positions=drawing.joints.reshape(-1, 3)).partition([points] * n), n)
        force_z = self._force_at(t[first])
        self._send('/robot/axial_force', sub, rr.Arrows3D.columns(
            origins=tips, vectors=dirs * (ARROW_SCALE * force_z)[:, None],
            labels=[f'{f:.2f} N' for f in force_z]), n)

    def warm_up(self) -> None:
        """Run the forward kinematics once (numba loads its compiled code), if there."""
        if self._fk is not None:
            self._fk(np.zeros(len(JOINT_NAMES)), needle_length=self.needle_length, rcm=self.rcm)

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
        self._scalars('/torque/measured', indexes, tq[:, 2])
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
        self._log_loops()  # friction samples that came before these velocities

    def log_friction_batch(
        self,
        stamps: Any,
        *,
        force: Any,
        bristle_state: Any,
        contact_length: Any,
        normal_load: Any,
        relative_velocity: Any,
        friction_torque: Any | None = None,
        spin_velocity: Any | None = None,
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
            friction_torque: predicted friction torque [N m] (NaN or None: not in the message).
            spin_velocity: tangential slip omega r [m/s] (likewise).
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
        for path, values in (('/torque/estimate', friction_torque),
                             ('/friction/spin_velocity', spin_velocity)):
            if values is not None:
                self._scalars(path, indexes, _as_array(values))
        self._scalars('/contact_length/estimate', indexes, _as_array(contact_length))
        pt, pl, pf = self._friction_pending
        self._friction_pending = (np.concatenate((pt, t)), np.concatenate(
            (pl, np.full(len(t), -1, np.int64) if log_ns is None else log_ns)),
            np.concatenate((pf, f)))
        self._log_loops()

    def _log_loops(self) -> None:
        """Pair each friction sample with the velocity sample of its stamp, in the loops.

        Friction is per velocity sample, but a live viewer may take a friction batch before
        the velocities it came from: unpaired friction samples wait (the newest 5000).
        """
        t, log_ns, f = self._friction_pending
        vt, vf, vs = self._velocity_hist
        order = np.argsort(vt, kind='stable')
        vt, vf, vs = vt[order], vf[order], vs[order]
        if len(t) == 0 or len(vt) == 0:  # nothing to pair yet: a longer velocity history waits
            self._velocity_hist = (vt[-20000:], vf[-20000:], vs[-20000:])
            return
        self._velocity_hist = (vt[-5000:], vf[-5000:], vs[-5000:])  # the newest 5000 kept
        i = np.clip(np.searchsorted(vt, t), 0, len(vt) - 1)
        match = np.abs(vt[i] - t) <= 1e-6
        if match.any():
            logs = None if np.all(log_ns[match] < 0) else log_ns
            sub = self._select(t, logs, match)
            self._points2d('/loops/slow', 'estimate', sub, vs[i[match]], f[match])
            self._points2d('/loops/fast', 'estimate', sub, vf[i[match]], f[match])
        wait = ~match
        wait[:max(0, len(t) - 5000)] = False
        self._friction_pending = (t[wait], log_ns[wait], f[wait])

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
        self._points2d('/cutting_vs_depth', 'estimate', indexes, depth, fc)
        punct = None if puncture_detected is None else _as_array(puncture_detected, bool)
        if punct is not None and punct.any():
            self._scalars('/forces/punctures', self._select(t, log_ns, punct),
                          fint[punct])
        self._events('estimate', t, log_ns, ph, punct, 'estimate')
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
        friction_torque: Any | None = None,
        needle_spin_rate: Any | None = None,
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
            friction_torque: true friction torque [N m] (NaN or None: not in the truth).
            needle_spin_rate: true spin rate [rad/s] (likewise).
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
        for path, col in (('/torque/truth', friction_torque), ('/spin/truth', needle_spin_rate)):
            if col is not None:
                self._scalars(path, indexes, _as_array(col))
        self._scalars('/forces/truth/cutting', indexes, fc)
        self._scalars('/forces/truth/inertial', indexes, _as_array(inertial_force))
        self._scalars('/forces/truth/puncture', indexes, _as_array(puncture_force))
        self._scalars('/velocity/truth/needle', indexes, vn)
        self._scalars('/velocity/truth/relative', indexes, vr)
        self._scalars('/acceleration/truth', indexes, _as_array(needle_acceleration))
        self._scalars('/contact_length/truth', indexes, _as_array(contact_length))
        self._scalars('/tip_depth/truth', indexes, depth)
        self._scalars('/phase/truth', indexes, ph.astype(np.float64))
        self._points2d('/loops/slow', 'truth', indexes, vr, ff)
        self._points2d('/loops/fast', 'truth', indexes, vn, ff)
        self._points2d('/cutting_vs_depth', 'truth', indexes, depth, fc)
        self._events('truth', t, log_ns, ph, None, 'truth')
        self._maybe_tissue(t, depth)


    def log_commands_batch(self, stamps: Any, positions: Any, *,
                           log_times_ns: Any | None = None) -> None:
        """Log the robot's reference (sensor_msgs/JointState ``joint_commands``).

        Args:
            stamps: header stamps [s].
            positions: (N, 5) commanded joint positions, contract joint order [m or rad].
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        indexes = self._indexes(t, None if log_times_ns is None else _as_array(log_times_ns,
                                                                                np.int64))
        insertion = _as_array(positions).reshape(len(t), -1)[:, INSERTION]
        self._scalars('/position/commanded', indexes, np.ascontiguousarray(insertion))

    def log_controller_batch(self, stamps: Any, *, commanded_velocity: Any, event: Any,
                             reason: Any, log_times_ns: Any | None = None) -> None:
        """Log the insertion controller's status (needle_msgs/InsertionStatus fields).

        Args:
            stamps: header stamps [s].
            commanded_velocity: the insertion velocity commanded [m/s].
            event: EVENT_* values (start, stop, end; 0 none).
            reason: the stop's REASON_* (Insert action) values.
            log_times_ns: log times [ns since the Unix epoch], or None.

        """
        t = _as_array(stamps)
        if len(t) == 0:
            return
        log_ns = None if log_times_ns is None else _as_array(log_times_ns, np.int64)
        self._scalars('/velocity/commanded', self._indexes(t, log_ns),
                      _as_array(commanded_velocity))
        events, reasons = _as_array(event, np.int64), _as_array(reason, np.int64)
        rows = np.flatnonzero(events > 0)
        if not len(rows):
            return
        texts, levels = [], []
        for i in rows:
            why = (StopReason(reasons[i]).name if reasons[i] in StopReason._value2member_map_
                   else str(reasons[i]))
            text, level = {1: ('Insert goal started', 'INFO'),
                           2: (f'Insert STOP: {why}', 'WARN'),
                           3: (f'Insert goal ended ({why})', 'INFO')}.get(
                               int(events[i]), (f'event {events[i]}', 'INFO'))
            texts.append(f'{self._clock(t[i])}  controller: {text}')
            levels.append(level)
        self._send('/events/controller',
                   self._indexes(t[rows], None if log_ns is None else log_ns[rows]),
                   rr.TextLog.columns(text=texts, level=levels), len(rows))


def log_run(logger: NeedleRerunLogger, run: Mapping[str, Mapping[str, np.ndarray]]) -> None:
    """Log a whole run (as `synthetic_run` returns, any subset of sources) in column batches."""
    methods: dict[str, Callable[..., None]] = {
        'wrench': logger.log_wrench_batch, 'joint_states': logger.log_joint_states_batch,
        'velocity': logger.log_velocity_batch, 'friction': logger.log_friction_batch,
        'cutting_force': logger.log_cutting_batch, 'sim/truth': logger.log_truth_batch,
        'joint_commands': logger.log_commands_batch,
        'insertion/status': logger.log_controller_batch,
    }
    for source, method in methods.items():  # wrench before robot, velocity before friction
        if source in run:
            fields = dict(run[source])
            stamps = fields.pop('stamps')
            method(stamps, **fields)
