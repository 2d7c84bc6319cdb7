"""The Rerun blueprint of a needle insertion: which views, what each shows, how they are laid out.

One blueprint for live runs and bags (`build_blueprint`); a bag without some topics leaves out the
views that would be empty. Every time series view shows one quantity with its unit (the unit of
each of its entities, `rerun_entities.unit_of`, is the one in the view's name), estimate against
truth; their time axes are linked. `VIEWS` lists the views by name with their kind and entity
paths, for the tests, the docs and the screenshot script (`view_blueprint` lays out one view on
its own).

Layout (1920x1080 with the side panels collapsed): forces, velocities and the other series on the
left in tabs, phase and events below them; the 3D robot, the friction-velocity loops (002 Figs.
6-8) and cutting force against depth (004 Fig. 8) on the right.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import rerun.blueprint as rrb
import rerun.blueprint.encodings as rrb_enc

from needle_force_estimator.rerun.entities import (
    JOINT_ENTITY_PATHS,
    LOG_TIMELINE,
    PLOTS,
    SOURCE_ENTITIES,
    STAMP_TIMELINE,
)

__all__ = ['VIEWS', 'ViewSpec', 'build_blueprint', 'missing_sources', 'view_blueprint']


@dataclass(frozen=True)
class ViewSpec:
    """One view of the blueprint.

    Attributes:
        name: display name, with the unit in brackets for time series (``Tip depth [m]``).
        kind: ``time_series``, ``plot`` (an x-y plot drawn in a 2D view), ``robot`` (3D),
            ``states`` (phase timeline) or ``events`` (text log).
        paths: the entities it shows (for a plot or the robot: its origin).
        unit: the unit of every entity of a time series (``''`` for the others).
        needs: the source (key of `SOURCE_ENTITIES`) without which it is empty, or None.

    """

    name: str
    kind: str
    paths: tuple[str, ...]
    unit: str = ''
    needs: str | None = None


def _series(name: str, unit: str, *paths: str, needs: str | None = None) -> ViewSpec:
    return ViewSpec(f'{name} [{unit}]', 'time_series', paths, unit, needs)


_ANGLES = tuple(p for p in JOINT_ENTITY_PATHS if JOINT_ENTITY_PATHS[p].endswith('[rad]'))
_LENGTHS = tuple(p for p in JOINT_ENTITY_PATHS if JOINT_ENTITY_PATHS[p].endswith('[m]'))

#: Every view, by name.
VIEWS: dict[str, ViewSpec] = {v.name: v for v in (
    _series('Axial force', 'N', '/forces/measured', '/forces/estimate/interaction',
            '/forces/truth/interaction', '/forces/punctures'),
    _series('Cutting force', 'N', '/forces/estimate/cutting', '/forces/truth/cutting',
            '/forces/truth/puncture'),
    _series('Friction force', 'N', '/friction/force', '/forces/estimate/friction',
            '/forces/truth/friction'),
    _series('Inertial force', 'N', '/forces/estimate/inertial', '/forces/truth/inertial'),
    _series('Needle velocity', 'm/s', '/velocity/fast', '/velocity/truth/needle',
            '/velocity/commanded'),
    _series('Relative velocity', 'm/s', '/velocity/slow', '/friction/relative_velocity',
            '/velocity/truth/relative'),
    _series('Acceleration', 'm/s^2', '/acceleration/estimate', '/acceleration/truth'),
    _series('Tip depth', 'm', '/tip_depth/estimate', '/tip_depth/truth'),
    _series('Contact length', 'm', '/contact_length/estimate', '/contact_length/truth'),
    _series('Bristle state', 'm', '/friction/bristle_state', needs='friction'),
    _series('Normal load', '-', '/friction/normal_load', needs='friction'),
    _series('Joint angles', 'rad', *_ANGLES, needs='joint_states'),
    _series('Joint positions', 'm', *_LENGTHS, '/position/insertion', '/position/commanded',
            needs='joint_states'),
    _series('Wrench force', 'N', '/wrench/force', needs='wrench'),
    _series('Wrench torque', 'N m', '/wrench/torque', needs='wrench'),
    _series('Friction torque', 'N m', '/torque/measured', '/torque/estimate', '/torque/truth'),
    _series('Spin', 'm/s', '/friction/spin_velocity', needs='friction'),
    _series('Spin rate', 'rad/s', '/spin/truth', needs='sim/truth'),
    ViewSpec('Phase: estimate and truth', 'states', ('/phase_state/estimate',
                                                     '/phase_state/truth')),
    ViewSpec('Events', 'events', ('/events',)),
    ViewSpec('Robot: schematic links posed by the joint states, force.z arrow', 'robot',
             ('/robot',), needs='joint_states'),
    ViewSpec('Friction vs v_s (slow observer)', 'plot', ('/loops/slow',)),
    ViewSpec('Friction vs v_f (fast observer)', 'plot', ('/loops/fast',)),
    ViewSpec('Cutting force vs tip depth', 'plot', ('/cutting_vs_depth',)),
)}
assert all(v.paths[0] in PLOTS for v in VIEWS.values() if v.kind == 'plot')

#: The views in each tab group of the layout.
_TABS: tuple[tuple[str, ...], ...] = (
    ('Axial force [N]', 'Cutting force [N]', 'Friction force [N]', 'Inertial force [N]'),
    ('Relative velocity [m/s]', 'Needle velocity [m/s]', 'Acceleration [m/s^2]'),
    ('Tip depth [m]', 'Contact length [m]', 'Joint positions [m]', 'Joint angles [rad]',
     'Bristle state [m]', 'Normal load [-]', 'Wrench force [N]', 'Wrench torque [N m]',
     'Friction torque [N m]', 'Spin [m/s]', 'Spin rate [rad/s]'),
)

#: The 3D view's fixed camera: eye, target (world frame [m], origin at the RCM, z up).
CAMERA = ((0.36, -0.50, 0.26), (0.0, 0.0, 0.13))


def _time_ranges() -> list[rrb.VisibleTimeRange]:
    """Everything up to the time cursor (the x-y plots accumulate their points)."""
    return [rrb.VisibleTimeRange(timeline, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
            for timeline in (STAMP_TIMELINE, LOG_TIMELINE)]


def _view(spec: ViewSpec) -> rrb.View:
    if spec.kind == 'time_series':
        return rrb.TimeSeriesView(
            name=spec.name, origin='/', contents=list(spec.paths),
            axis_x=rrb.TimeAxis(link='LinkToGlobal'),
            plot_legend=rrb.PlotLegend(corner='LeftTop', visible=True))
    if spec.kind == 'plot':
        return rrb.Spatial2DView(name=spec.name, origin=spec.paths[0],
                                 time_ranges=_time_ranges(),
                                 background=rrb.Background(color=(18, 18, 22)))
    if spec.kind == 'robot':
        eye, target = CAMERA
        return rrb.Spatial3DView(
            name=spec.name, origin=spec.paths[0],
            eye_controls=rrb.EyeControls3D(kind='Orbital', position=eye, look_target=target,
                                           eye_up=(0.0, 0.0, 1.0)),
            line_grid=rrb.LineGrid3D(visible=False),
            background=rrb.Background(color=(18, 18, 22)))
    if spec.kind == 'states':
        return rrb.StateTimelineView(name=spec.name, origin='/', contents=list(spec.paths),
                                     time_view=rrb.TimeAxis(link='LinkToGlobal'))
    if spec.kind == 'events':
        return rrb.TextLogView(
            name=spec.name, origin=spec.paths[0],
            columns=rrb.TextLogColumns(
                timeline_columns=[rrb_enc.TimelineColumn(STAMP_TIMELINE, visible=False),
                                  rrb_enc.TimelineColumn(LOG_TIMELINE, visible=False)],
                text_log_columns=[
                    rrb_enc.TextLogColumn('LogLevel', visible=True),
                    rrb_enc.TextLogColumn('Body', visible=True),
                    rrb_enc.TextLogColumn('EntityPath', visible=False)]),
            format_options=rrb.TextLogFormat(monospace_body=True))
    raise ValueError(f'unknown view kind {spec.kind!r}')


def _panels() -> list[rrb.BlueprintPanel | rrb.SelectionPanel | rrb.TimePanel]:
    return [rrb.BlueprintPanel(state='collapsed'), rrb.SelectionPanel(state='collapsed'),
            rrb.TimePanel(state='collapsed', timeline=STAMP_TIMELINE,
                         play_state='following')]


def build_blueprint(*, missing: Sequence[str] = (), robot: bool = True) -> rrb.Blueprint:
    """Lay out the needle views.

    Args:
        missing: Sources (keys of `SOURCE_ENTITIES`) known to be absent; the views that need
            them are left out.
        robot: False leaves out the 3D robot (the simulator's kinematics are not installed).

    Returns:
        The blueprint, side panels collapsed, the time panel on the stamp timeline.

    """
    absent = set(missing)
    keep = {name for name, spec in VIEWS.items()
            if (spec.needs is None or spec.needs not in absent)
            and (robot or spec.kind != 'robot')}

    def views(names: Sequence[str]) -> list[rrb.View]:
        return [_view(VIEWS[n]) for n in names if n in keep]

    left: list[rrb.Container] = [rrb.Tabs(*tabs) for tabs in
                                 (views(group) for group in _TABS) if tabs]
    left.append(rrb.Horizontal(*views(['Phase: estimate and truth', 'Events']),
                               column_shares=[1, 1]))
    plots = views(['Friction vs v_s (slow observer)', 'Friction vs v_f (fast observer)'])
    right: list[rrb.View | rrb.Container] = [*views(
        ['Robot: schematic links posed by the joint states, force.z arrow'])]
    right += [rrb.Horizontal(*plots), *views(['Cutting force vs tip depth'])]
    layout = rrb.Horizontal(
        rrb.Vertical(*left, row_shares=[3, 2, 2, 2][:len(left)]),
        rrb.Vertical(*right, row_shares=[3, 3, 3][-len(right):]),
        column_shares=[11, 9])
    return rrb.Blueprint(layout, *_panels())


def view_blueprint(name: str) -> rrb.Blueprint:
    """A blueprint with the view ``name`` of `VIEWS` alone (screenshots, docs)."""
    return rrb.Blueprint(_view(VIEWS[name]), *_panels())


def missing_sources(present: Mapping[str, bool]) -> list[str]:
    """Return the sources (keys of `SOURCE_ENTITIES`) whose flag in ``present`` is False."""
    return [name for name in SOURCE_ENTITIES if not present.get(name, False)]
