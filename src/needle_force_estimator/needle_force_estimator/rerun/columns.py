"""Column batches into a Rerun recording: timelines, scalars, events, x-y plot points.

`RecordingColumns` is the plumbing under `~.views.NeedleRerunLogger`: every batch goes out as
one ``send_columns`` per entity (rows counted in ``rows``), indexed on the stamp timeline (a
duration, or a timestamp for Unix stamps) and, when known, the log time.
"""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

import numpy as np
import rerun as rr

from .entities import LOG_TIMELINE, PHASE_NAMES, STAMP_TIMELINE
from .plots import PlotFrame
from .style import COLORS, MM, TRUTH_COLOR

__all__ = ['RecordingColumns']


class RecordingColumns:
    """Helpers that send column batches; the subclass sets the attributes below.

    Attributes:
        recording: The recording logged to.
        rows: Rows sent per entity path.

    """

    recording: rr.RecordingStream
    rows: dict[str, int]
    _unix: bool | None
    _last_phase: dict[str, int]
    _frames: dict[str, PlotFrame]
    _frame_versions: dict[str, int]

    def _log_axes(self, plot: str) -> None:
        frame = self._frames[plot]
        if self._frame_versions.get(plot) == frame.version:
            return
        self._frame_versions[plot] = frame.version
        rec = self.recording
        lines, grid = frame.axes_geometry()
        rec.log(f'{plot}/axes/frame', rr.LineStrips2D(lines, radii=rr.Radius.ui_points(1.0),
                                                      colors=[(170, 170, 170)], draw_order=5.0),
                static=True)
        rec.log(f'{plot}/axes/grid', rr.LineStrips2D(grid, radii=rr.Radius.ui_points(0.5),
                                                     colors=[(75, 75, 80)], draw_order=1.0),
                static=True)
        pos, text = frame.tick_labels()
        rec.log(f'{plot}/axes/labels', rr.Points2D(pos, labels=text, radii=0.0,
                                                   colors=[(230, 230, 230)], show_labels=True,
                                                   draw_order=30.0), static=True)
        estimate_color = COLORS['cutting' if plot.startswith('/cutting') else 'friction']
        rec.log(f'{plot}/axes/legend', rr.Points2D(
            frame.legend_positions(2), labels=['estimate', 'truth'],
            colors=[estimate_color, TRUTH_COLOR], radii=rr.Radius.ui_points(4.0),
            show_labels=True, draw_order=30.0), static=True)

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
        names = [PHASE_NAMES[p] if 0 <= p < len(PHASE_NAMES) else str(p) for p in phase[change]]
        if len(change):
            self._send(f'/phase_state/{source}',
                       self._indexes(stamps[change], None if log_ns is None else log_ns[change]),
                       rr.StateChange.columns(state=names), len(change))
        rows: list[tuple[int, str, str]] = [
            (int(i), f'{label}: phase -> {name}', 'INFO') for i, name in zip(change, names,
                                                                           strict=True)]
        if punctures is not None:
            for i in np.flatnonzero(punctures):
                rows.append((int(i), f'{label}: PUNCTURE detected', 'WARN'))
        if not rows:
            return
        rows.sort(key=lambda r: r[0])
        idx = np.array([r[0] for r in rows])
        rows = [(i, f'{self._clock(stamps[i])}  {text}', level) for i, text, level in rows]
        indexes = self._indexes(stamps[idx], None if log_ns is None else log_ns[idx])
        # one entity per source: the viewer's text log mixes up the levels of rows from
        # chunks that overlap in time
        self._send(f'/events/{source}', indexes,
                   rr.TextLog.columns(text=[r[1] for r in rows], level=[r[2] for r in rows]),
                   len(rows))

    def _clock(self, stamp: float) -> str:
        """A stamp as the events table shows it: seconds, or UTC time of day (Unix stamps)."""
        if self._unix:
            t = datetime.fromtimestamp(float(stamp), tz=timezone.utc)
            return t.strftime('%H:%M:%S.%f')[:-3]
        return f'{stamp:8.3f} s'

    def _points2d(self, plot: str, kind: str, indexes: list[Any], x: np.ndarray,
                  y: np.ndarray) -> None:
        """Points of an x-y plot: ``x`` [m or m/s] drawn in mm(/s), ``y`` [N]."""
        if len(x) == 0:
            return
        frame = self._frames[plot]
        xd = x * MM
        if frame.include(xd, y):
            self._log_axes(plot)
        self._send(f'{plot}/{kind}', indexes, rr.Points2D.columns(positions=frame.canvas(xd, y)),
                   len(x))
