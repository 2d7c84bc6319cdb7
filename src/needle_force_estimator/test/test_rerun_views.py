"""Tests of the Rerun views: core logger, .rrd output, the bag and live paths of ``rerun_view``."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

PKG_DIR = Path(__file__).resolve().parent.parent
SIM_DIR = PKG_DIR.parent / 'needle_robot_sim'
for _path in (PKG_DIR, SIM_DIR):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import rerun as rr  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402
from rerun_fixtures import read_blueprint, synthetic_run, write_run_bag  # noqa: E402

from needle_common.robot_geometry import JOINT_NAMES  # noqa: E402
from needle_force_estimator.cli import rerun_view as tool  # noqa: E402
from needle_force_estimator.rerun import analytics  # noqa: E402
from needle_force_estimator.rerun import bag_source as rerun_bag  # noqa: E402
from needle_force_estimator.rerun import blueprint as rb  # noqa: E402
from needle_force_estimator.rerun import entities as ent  # noqa: E402
from needle_force_estimator.rerun import live as rerun_live  # noqa: E402
from needle_force_estimator.rerun import views as rv  # noqa: E402

RERUN = Path(sys.executable).parent / 'rerun'
REFERENCE_BAG = PKG_DIR.parent.parent / 'bags' / 'insert_12mm_s'
DURATION = 6.0
JOINT_RATE = 1000.0
WRENCH_RATE = 200.0
ROBOT_RATE = 50.0


def rerun_env() -> dict[str, str]:
    """Environment for the rerun CLI with analytics off."""
    return analytics.disable_analytics(dict(os.environ))


def verify(path: Path) -> None:
    """``rerun rrd verify`` must accept the file."""
    result = subprocess.run([str(RERUN), 'rrd', 'verify', str(path)], capture_output=True,
                            text=True, env=rerun_env(), timeout=120, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'verified without error' in result.stdout + result.stderr


def read_rows(path: Path) -> tuple[dict[str, int], set[str], dict[str, set[str]]]:
    """Rows per time-indexed entity, static entities, and timelines per entity."""
    rows: dict[str, int] = {}
    static: set[str] = set()
    timelines: dict[str, set[str]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return rows, static, timelines


def read_scalars(path: Path, entity: str) -> np.ndarray:
    """All scalar values of one entity, in stamp order."""
    stamps: list[np.ndarray] = []
    values: list[np.ndarray] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        col = batch.column(names.index('Scalars:scalars')).to_pylist()
        values.append(np.array([v[0] for v in col]))
        stamps.append(np.array(batch.column(names.index(ent.STAMP_TIMELINE))
                               .cast('int64').to_pylist()))
    order = np.argsort(np.concatenate(stamps), kind='stable')
    return np.concatenate(values)[order]


def expected_rows(run: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
    """Rows each entity should hold for a run logged with every source."""
    n_joint = len(run['joint_states']['stamps'])
    n_wrench = len(run['wrench']['stamps'])
    n_robot = len(np.unique(np.floor(run['joint_states']['stamps'] * ROBOT_RATE)))
    punctures = int(run['cutting_force']['puncture_detected'].sum())

    def changes(phase: np.ndarray) -> int:
        return int((np.diff(phase, prepend=-1) != 0).sum())

    rows: dict[str, int] = {}
    for path in ent.ENTITY_PATHS:
        if path.startswith('/robot/'):
            rows[path] = n_robot
        elif path.startswith('/phase_state/'):
            source = 'cutting_force' if path.endswith('estimate') else 'sim/truth'
            rows[path] = changes(run[source]['phase'])
        elif path == '/forces/punctures':
            rows[path] = punctures
        elif path == '/events/estimate':
            rows[path] = changes(run['cutting_force']['phase']) + punctures
        elif path == '/events/truth':
            rows[path] = changes(run['sim/truth']['phase'])
        elif path == '/events/controller':
            rows[path] = int((run['insertion/status']['event'] > 0).sum())
        elif path == '/position/commanded':
            rows[path] = len(run['joint_commands']['stamps'])
        elif path.startswith(('/joints/', '/velocity/fast', '/velocity/slow', '/friction/',
                              '/position/', '/acceleration/estimate', '/contact_length/estimate',
                              '/loops/slow/estimate', '/loops/fast/estimate',
                              '/torque/estimate')):
            rows[path] = n_joint
        else:
            rows[path] = n_wrench
    return rows


@pytest.fixture(scope='module')
def run() -> dict[str, dict[str, np.ndarray]]:
    """A 6 s synthetic run: 1 kHz joint states/estimates, 200 Hz wrench/cutting/truth."""
    return synthetic_run(DURATION, joint_rate=JOINT_RATE, wrench_rate=WRENCH_RATE)


def test_entity_paths_are_documented_and_unique() -> None:
    assert len(ent.ENTITY_PATHS) == len(set(ent.ENTITY_PATHS))
    assert all(p.startswith('/') and desc for p, desc in ent.ENTITY_PATHS.items())
    covered = {p for paths in ent.SOURCE_ENTITIES.values() for p in paths}
    assert covered == set(ent.ENTITY_PATHS)


def test_saved_recording_verifies_and_reads_back(
    run: dict[str, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    path = tmp_path / 'run.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(path, default_blueprint=rb.build_blueprint())
    logger = rv.NeedleRerunLogger(rec, robot_rate=ROBOT_RATE)
    rv.log_run(logger, run)
    rec.flush()
    rec.disconnect()

    verify(path)
    rows, static, timelines = read_rows(path)
    expected = expected_rows(run)
    assert {p: rows.get(p, 0) for p in expected} == expected
    assert set(ent.STATIC_ENTITY_PATHS) <= static
    for path_ in ent.ENTITY_PATHS:
        assert expected[path_] > 0, path_
        assert {ent.STAMP_TIMELINE, ent.LOG_TIMELINE} <= timelines[path_], path_
    np.testing.assert_allclose(read_scalars(path, '/forces/measured'),
                               run['wrench']['force'][:, 2])
    np.testing.assert_allclose(read_scalars(path, '/forces/truth/cutting'),
                               run['sim/truth']['cutting_force'])
    assert RrdReader(path).blueprints(), 'the blueprint is stored with the recording'


def static_labels(path: Path, entity: str) -> list[str]:
    """The labels of a static Points2D entity."""
    for chunk in RrdReader(path).stream():
        if chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            return batch.column(batch.schema.names.index('Points2D:labels')).to_pylist()[-1]
    raise AssertionError(f'no static {entity}')


def test_blueprint_of_a_short_recording(tmp_path: Path) -> None:
    path = tmp_path / 'short.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(path, default_blueprint=rb.build_blueprint())
    logger = rv.NeedleRerunLogger(rec, robot_rate=ROBOT_RATE)
    rv.log_run(logger, synthetic_run(3.0))
    rec.flush()
    rec.disconnect()
    stored = read_blueprint(path)
    rows, static, _ = read_rows(path)
    views = stored['views']
    assert set(views) == set(rb.VIEWS)
    classes = {'time_series': 'TimeSeries', 'plot': '2D', 'robot': '3D',
               'states': 'StateTimeline', 'events': 'TextLog'}
    shown: set[str] = set()
    for name, spec in rb.VIEWS.items():
        view = views[name]
        assert view['class'] == classes[spec.kind], (name, view)
        if spec.kind in ('time_series', 'states'):
            assert view['queries'] == spec.paths, (name, view)
            assert view['time_link'] == 2, (name, view)  # LinkToGlobal: linked time axes
        else:
            assert view['origin'] == spec.paths[0], (name, view)
        if spec.kind == 'time_series':  # one quantity per view, with its unit
            assert name.endswith(f' [{spec.unit}]'), name
            for entity in spec.paths:
                assert ent.unit_of(entity) == spec.unit, (name, entity)
                assert rows.get(entity, 0) > 0, (name, entity)
                shown.add(entity)
        elif spec.kind == 'states':
            shown.update(spec.paths)
        else:
            shown.update(p for p in ent.ENTITY_PATHS if p.startswith(spec.paths[0]))
    # every time-indexed entity is in a view, but the numeric phase (shown as states)
    assert set(ent.ENTITY_PATHS) - shown == {'/phase/estimate', '/phase/truth'}
    assert stored['panels'] == {'blueprint_panel': 2, 'selection_panel': 2, 'time_panel': 2}
    # the x-y plots: axes with units, a legend, points of estimate and truth
    for plot, (x_label, y_label) in ent.PLOTS.items():
        assert {f'{plot}/axes/{part}' for part in ('frame', 'grid', 'labels', 'legend')} <= static
        labels = static_labels(path, f'{plot}/axes/labels')
        assert labels[-4:] == [x_label, y_label, '', ''] and '[' in x_label and '[' in y_label
        assert static_labels(path, f'{plot}/axes/legend') == ['estimate', 'truth']
        assert rows[f'{plot}/estimate'] > 0 and rows[f'{plot}/truth'] > 0
    for entity in ent.ROBOT_ENTITY_PATHS:
        assert rows[entity] > 0, entity
    # without the joint states (or the simulator's kinematics) no robot and no joint views
    no_joints = {v.name for v in rb.VIEWS.values() if v.needs == 'joint_states'}
    assert len(no_joints) == 3
    for blueprint in (rb.build_blueprint(missing=['joint_states']),
                      rb.build_blueprint(robot=False)):
        other = tmp_path / 'other.rrd'
        rec = rr.RecordingStream(tool.APPLICATION_ID)
        rec.save(other, default_blueprint=blueprint)
        rec.disconnect()
        left_out = set(rb.VIEWS) - set(read_blueprint(other)['views'])
        assert left_out in (no_joints, {rb.VIEWS[n].name for n in rb.VIEWS
                                        if rb.VIEWS[n].kind == 'robot'}), left_out


def test_plot_frame_axes_and_growth() -> None:
    from needle_force_estimator.rerun.plots import PlotFrame, nice_limits

    assert nice_limits(-0.3, 4.2) == (-1.0, 5.0, 1.0)
    assert nice_limits(0.0, 96.0) == (0.0, 100.0, 20.0)
    frame = PlotFrame('v [mm/s]', 'F [N]', (-8.0, 8.0), (-1.2, 1.2), symmetric=True)
    assert frame.x_lim == (-10.0, 10.0) and frame.y_lim == (-1.5, 1.5)
    (x0, x1), (y0, y1) = frame.x_lim, frame.y_lim
    assert (x1 - x0) / (frame.y_scale * (y1 - y0)) == pytest.approx(1.6)  # the aspect
    np.testing.assert_allclose(frame.canvas(np.array([2.0]), np.array([1.0])),
                               [[2.0, -frame.y_scale]])  # y up on a y-down canvas
    scale = frame.y_scale
    assert not frame.include(np.array([1.0]), np.array([0.5]))
    assert frame.include(np.array([-20.0]), np.array([0.5]))
    assert frame.x_lim == (-20.0, 20.0) and frame.y_scale == scale and frame.version == 1
    xt, yt = frame.ticks()
    assert xt[0] == -20.0 and xt[-1] == 20.0 and yt[0] == -1.5 and yt[-1] == 1.5
    pos, text = frame.tick_labels()
    assert text[-4:] == ['v [mm/s]', 'F [N]', '', '']
    assert len(pos) == len(text) == len(xt) + len(yt) + 4


def test_robot_drawing_keeps_the_output_link_on_the_needle_axis() -> None:
    from needle_force_estimator.rerun.robot import robot_drawing
    from needle_robot_sim.kinematics import forward_kinematics

    for q in ([0.0, 0.0, 0.05, 0.0, 0.0], [0.4, -0.3, 0.08, 1.0, 0.0], [-1.0, 0.5, 0.0, 0, 0]):
        pose = forward_kinematics(q, needle_length=0.2)
        drawing = robot_drawing(np.array([q[0]]), pose.direction[None], pose.base[None],
                                np.zeros(3))
        k = -pose.direction
        for point in drawing.rail[0]:  # on the needle line through the RCM
            np.testing.assert_allclose(np.cross(point, k), 0.0, atol=1e-12)
        for segment in (3, 4, 6):  # the cranks stay parallel to the needle
            a, b = drawing.links[0, segment]
            np.testing.assert_allclose(np.cross(b - a, k), 0.0, atol=1e-12)
        for segment in (2, 5, 7, 8):  # the couplers stay parallel to the base link
            a, b = drawing.links[0, segment]
            np.testing.assert_allclose(np.cross(b - a, drawing.links[0, 2, 1]
                                                - drawing.links[0, 2, 0]), 0.0, atol=1e-12)
        np.testing.assert_allclose(drawing.carriage[0].mean(axis=0), pose.base, atol=1e-12)


def test_robot_view_needs_no_simulator(monkeypatch: pytest.MonkeyPatch) -> None:
    from needle_common.robot_geometry import needle_axis
    from needle_robot_sim.kinematics import forward_kinematics

    for q in ([0.0, 0.0, 0.05, 0.0, 0.0], [0.4, -0.3, 0.08, 1.0, 0.0], [-1.0, 0.5, 0.0, 0, 0]):
        shared, simulated = needle_axis(q, rcm=[0.1, 0.0, 0.2]), forward_kinematics(
            q, rcm=[0.1, 0.0, 0.2])
        for name in ('direction', 'tip', 'base'):
            np.testing.assert_allclose(getattr(shared, name), getattr(simulated, name),
                                       rtol=0, atol=1e-15)
    monkeypatch.setitem(sys.modules, 'needle_robot_sim', None)  # import fails
    monkeypatch.setitem(sys.modules, 'needle_robot_sim.kinematics', None)
    logger = rv.NeedleRerunLogger(rr.RecordingStream(tool.APPLICATION_ID))
    assert logger.robot_available


def test_unix_time_stamps_use_a_timestamp_timeline(tmp_path: Path) -> None:
    small = synthetic_run(0.5, start=1.7e9)
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(tmp_path / 'unix.rrd')
    logger = rv.NeedleRerunLogger(rec)
    rv.log_run(logger, small)
    assert logger._unix is True
    rec.flush()
    rec.disconnect()
    verify(tmp_path / 'unix.rrd')


def test_bag_to_rrd_through_the_cli(
    run: dict[str, dict[str, np.ndarray]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'bag'
    write_run_bag(bag, run)
    out = tmp_path / 'bag.rrd'
    assert tool.main(['--bag', str(bag), '--save', str(out)]) == 0
    captured = capsys.readouterr()
    assert 'missing topic' not in captured.err
    assert 'holds no estimates' not in captured.err
    assert 'real time' in captured.out
    verify(out)
    rows, static, _ = read_rows(out)
    expected = expected_rows(run)
    assert {p: rows.get(p, 0) for p in expected} == expected
    assert '/robot/tissue' in static
    direct = tmp_path / 'direct.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(direct, default_blueprint=rb.build_blueprint())
    rec.disconnect()
    assert read_blueprint(out) == read_blueprint(direct)  # the live runs' blueprint
    np.testing.assert_allclose(read_scalars(out, '/velocity/slow'),
                               run['velocity']['velocity_slow'])


def test_mcap_chunks_read_directly_match_bagio(
    run: dict[str, dict[str, np.ndarray]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from needle_force_estimator.bag import BagReader

    bag = tmp_path / 'bag'
    write_run_bag(bag, run)
    outs = {}
    for name in ('mcap', 'bagio'):
        if name == 'bagio':  # the generic path, through BagReader.messages
            monkeypatch.setattr(rerun_bag, 'read_mcap_messages', lambda reader, present: None)
        with BagReader(bag) as reader:
            present, _ = tool.check_bag_topics(reader.topics, '/needle')
            if name == 'mcap':
                direct = tool.read_mcap_messages(reader, present)
                assert direct is not None
                for source, (log_ns, msgs) in direct.items():
                    expected = [(m.timestamp_ns, m.data) for m in reader.messages(
                        [present[source]])]
                    assert [(int(t), msgs.data(i)) for i, t in enumerate(log_ns)] == expected
            outs[name] = tmp_path / f'{name}.rrd'
            rec = rr.RecordingStream(tool.APPLICATION_ID)
            rec.save(outs[name])
            counts = tool.log_bag(rv.NeedleRerunLogger(rec, robot_rate=ROBOT_RATE), reader,
                                  present)
            rec.flush()
            rec.disconnect()
        assert counts == {s: len(run[s]['stamps']) for s in run}
    assert read_rows(outs['mcap']) == read_rows(outs['bagio'])
    for entity in ('/forces/measured', '/joints/needle_insertion', '/friction/force',
                   '/forces/estimate/cutting', '/phase/truth'):
        np.testing.assert_array_equal(read_scalars(outs['mcap'], entity),
                                      read_scalars(outs['bagio'], entity))


def test_reference_bag_converts_and_verifies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert REFERENCE_BAG.is_dir(), f'reference bag missing: {REFERENCE_BAG}'
    out = tmp_path / 'ref.rrd'
    assert tool.main(['--bag', str(REFERENCE_BAG), '--save', str(out)]) == 0
    captured = capsys.readouterr()
    assert 'real time' in captured.out
    verify(out)
    rows, static, _ = read_rows(out)
    n_joint, n_wrench = 26970, 5394  # bags/README.md
    for source, n in (('joint_states', n_joint), ('wrench', n_wrench), ('sim/truth', n_wrench)):
        for path in ent.SOURCE_ENTITIES[source]:
            if path.startswith('/robot/'):
                assert 0.045 * n_joint <= rows[path] <= 0.055 * n_joint, (path, rows[path])
            elif path in ent.EVENT_ENTITY_PATHS:
                assert 1 <= rows[path] <= 100, (path, rows[path])
            else:
                assert rows[path] == n, (path, rows[path], n)
    assert '/robot/tissue' in static
    assert [ln.split()[3] for ln in captured.err.splitlines() if 'missing topic' in ln] == [
        '/needle/velocity', '/needle/friction', '/needle/cutting_force']
    assert f'rerun_view: {REFERENCE_BAG} holds no estimates' in captured.err


def test_bag_without_estimates_reports_each_missing_topic(
    run: dict[str, dict[str, np.ndarray]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'raw'
    write_run_bag(bag, {k: run[k] for k in ('joint_states', 'wrench')})
    out = tmp_path / 'raw.rrd'
    assert tool.main(['--bag', str(bag), '--save', str(out)]) == 0
    err = capsys.readouterr().err
    # one line says where the estimates are, with the commands to get and view them
    assert err.splitlines()[-1] == (
        f"rerun_view: {bag} holds no estimates (a raw recording); to see them, view "
        f"process_bag's output: ros2 run needle_force_estimator process_bag {bag} raw_estimated "
        "&& ros2 run needle_force_estimator rerun_view --bag raw_estimated")
    lines = [ln for ln in err.splitlines() if 'missing topic' in ln]
    assert [ln.split()[3] for ln in lines] == [
        '/needle/velocity', '/needle/friction', '/needle/cutting_force', '/needle/sim/truth']
    assert lines[0] == ('rerun_view: missing topic /needle/velocity '
                        '(needle_msgs/msg/VelocityEstimate): ' + tool.MISSING_VIEWS['velocity'])
    verify(out)
    rows, _, _ = read_rows(out)
    for source in ('joint_states', 'wrench'):
        for path in ent.SOURCE_ENTITIES[source]:
            assert rows.get(path, 0) > 0, path
    for source in ('velocity', 'friction', 'cutting_force', 'sim/truth'):
        for path in ent.SOURCE_ENTITIES[source]:
            assert path not in rows, path


def test_a_bag_with_some_estimates_gets_no_hint(
    run: dict[str, dict[str, np.ndarray]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'friction_only'
    write_run_bag(bag, {k: run[k] for k in ('joint_states', 'wrench', 'friction')})
    assert tool.main(['--bag', str(bag), '--save', str(tmp_path / 'f.rrd')]) == 0
    err = capsys.readouterr().err
    assert 'missing topic /needle/velocity' in err
    assert 'holds no estimates' not in err


def test_bag_without_needle_topics_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'other'
    write_run_bag(bag, {'wrench': synthetic_run(0.1)['wrench']}, namespace='/robot')
    assert tool.main(['--bag', str(bag), '--save', str(tmp_path / 'x.rrd')]) == 2
    err = capsys.readouterr().err
    assert err.count('missing topic') == 6
    assert 'none of the needle topics under /needle' in err
    assert tool.main(['--bag', str(bag), '--topics-namespace', '/robot',
                      '--save', str(tmp_path / 'y.rrd')]) == 0


def test_missing_bag_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert tool.main(['--bag', str(tmp_path / 'nope'), '--save', str(tmp_path / 'z.rrd')]) == 2
    assert 'no such bag' in capsys.readouterr().err


def test_columnar_decoding_matches_the_decoder_on_mixed_layouts() -> None:
    from needle_force_estimator.bag import needle_message, serialize, typestore

    typename = 'needle_msgs/msg/FrictionEstimate'
    datas = [
        serialize(needle_message('FrictionEstimate', stamp_ns=i * 1_000_000,
                                 frame_id='x' * (i % 3), model=m, force=0.1 * i,
                                 bristle_state=1e-6 * i), typename)
        for i, m in enumerate(['I', 'III-B', 'karnopp', 'II'] * 5)
    ]
    datas.append(serialize(needle_message('FrictionEstimate', stamp_ns=7, force=2.0),
                           typename, little_endian=False))
    store = typestore()

    def decode(data: bytes) -> object:
        return store.deserialize_cdr(data, typename)

    cols = tool.decode_columns(store, typename, datas,
                               ('header.stamp.nanosec', 'force', 'bristle_state'), decode)
    for i, data in enumerate(datas):
        msg = store.deserialize_cdr(data, typename)
        assert cols['header.stamp.nanosec'][i] == msg.header.stamp.nanosec
        assert cols['force'][i] == msg.force
        assert cols['bristle_state'][i] == msg.bristle_state


def test_forward_kinematics_drives_the_needle_line(tmp_path: Path) -> None:
    from needle_robot_sim.kinematics import forward_kinematics

    path = tmp_path / 'fk.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(path)
    logger = rv.NeedleRerunLogger(rec, needle_length=0.2)
    q = np.array([[0.3, 0.2, 0.05, 0.0, 0.0]])
    logger.log_joint_states_batch([0.0], q, log_times_ns=[0])
    rec.flush()
    rec.disconnect()
    pose = forward_kinematics(q[0], needle_length=0.2)
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == '/robot/needle' and not chunk.is_static:
            batch = chunk.to_record_batch()
            strips = batch.column(batch.schema.names.index('LineStrips3D:strips')).to_pylist()
            assert len(strips[0]) == 1, 'one strip per row'
            strip = strips[0][0]
            np.testing.assert_allclose(np.array(strip[0]), pose.base, atol=1e-6)
            np.testing.assert_allclose(np.array(strip[1]), pose.tip, atol=1e-6)
            break
    else:
        pytest.fail('no needle line logged')


def test_cli_flags() -> None:
    parser = tool.build_parser()
    args = parser.parse_args(['--connect'])
    assert args.connect == tool.DEFAULT_CONNECT_URL and args.bind == '127.0.0.1'
    assert parser.parse_args(['--connect', 'rerun+http://127.0.0.1:1/proxy']).connect.endswith(
        ':1/proxy')
    assert parser.parse_args([]).topics_namespace == '/needle'
    with pytest.raises(SystemExit):
        parser.parse_args(['--save', 'a.rrd', '--serve'])
    with pytest.raises(SystemExit):
        tool.main(['--duration', '0', '--save', 'never.rrd'])
    assert tool.topic_name('/needle', 'sim/truth') == '/needle/sim/truth'
    assert tool.topic_name('/', 'wrench') == '/wrench'


def test_analytics_are_off_for_children(tmp_path: Path) -> None:
    env = analytics.disable_analytics({})
    assert env == {'CI': '1'}
    assert analytics.disable_analytics({'CI': 'true'}) == {'CI': 'true'}
    assert analytics.disable_analytics({'FORCE_RERUN_ANALYTICS': '1'}) == {'CI': '1'}
    opted_in = {analytics.ANALYTICS_OPT_IN: '1', 'FORCE_RERUN_ANALYTICS': '1'}
    assert analytics.disable_analytics(dict(opted_in)) == opted_in
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(tmp_path / 'a.rrd')
    rec.log('/x', rr.Scalars([1.0]))
    rec.flush()
    rec.disconnect()
    # `rrd verify` does start the analytics pipeline when nothing turns it off
    child = {k: v for k, v in os.environ.items()
             if k not in ('CI', 'FORCE_RERUN_ANALYTICS', analytics.ANALYTICS_OPT_IN)}
    result = subprocess.run([str(RERUN), 'rrd', 'verify', str(tmp_path / 'a.rrd')],
                            capture_output=True, text=True, timeout=60, check=False,
                            env={**analytics.disable_analytics(child),
                                 'RUST_LOG': 're_analytics=debug'})
    assert result.returncode == 0, result.stderr
    assert 'Analytics disabled on CI' in result.stderr
    assert 'initialized analytics pipeline' not in result.stderr


def test_stream_account_counts_gaps_and_repeats() -> None:
    account = rerun_live.StreamAccount()
    t = np.arange(200) * 1e-3
    kept = np.delete(t, [60, 61, 62, 150])  # 4 lost
    kept = np.insert(kept, 100, kept[100])  # 1 repeated
    for part in np.array_split(kept, 7):
        account.add(part)
    assert (account.received, account.missing, account.repeated) == (len(kept), 4, 1)
    assert account.period == pytest.approx(1e-3)
    assert account.line('/needle/x') == ('/needle/x: 197 received, 4 missing (stamp gaps at '
                                         '1000 Hz), 1 repeated stamps')
    few = rerun_live.StreamAccount()
    few.add(t[:10])
    assert (few.received, few.missing, few.period) == (10, 0, None)


def test_live_source_drains_and_logs_in_batches(tmp_path: Path) -> None:
    rclpy = pytest.importorskip('rclpy')
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    path = tmp_path / 'live.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(path)
    logger = rv.NeedleRerunLogger(rec)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=100 + os.getpid() % 100)
    n = 300
    try:
        source = rerun_live.LiveSource(logger, namespace='/needle_test', context=ctx)
        talker = rclpy.create_node('talker', namespace='/needle_test', context=ctx)
        js_pub = talker.create_publisher(JointState, 'joint_states', qos_profile_sensor_data)
        wr_pub = talker.create_publisher(WrenchStamped, 'wrench', qos_profile_sensor_data)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and (js_pub.get_subscription_count() == 0
                                               or wr_pub.get_subscription_count() == 0):
            time.sleep(0.01)  # discovery: poll the graph, bounded by the deadline
        for k in range(n):  # a burst faster than 1 kHz, nothing taken while it is sent
            js = JointState(name=list(JOINT_NAMES), position=[0.0, 0.0, 0.001 * k, 0.0, 0.0])
            js.header.stamp.sec, js.header.stamp.nanosec = 0, k * 1_000_000
            js_pub.publish(js)
            if k % 5 == 0:
                wr = WrenchStamped()
                wr.header.stamp = js.header.stamp
                wr.wrench.force.z = 0.1 * k
                wr_pub.publish(wr)
        while time.monotonic() < deadline and (
                source.accounts['joint_states'].received + len(source._datas['joint_states'])
                < n):
            source.drain()
            time.sleep(0.01)
        source.drain()
        source.flush()
        assert source.pending() == 0
        summary = source.summary()
        source.destroy()
        talker.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    rec.flush()
    rec.disconnect()
    joints = source.accounts['joint_states']
    assert joints.received + joints.missing == n, summary  # best effort, local: all or counted
    assert joints.received >= 0.9 * n, summary
    assert summary[0].startswith('/needle_test/joint_states: ')
    assert summary[2].startswith('no messages on /needle_test/velocity')
    rows, _, _ = read_rows(path)
    assert rows['/joints/needle_insertion'] == joints.received
    assert rows['/forces/measured'] == source.accounts['wrench'].received
    assert rows['/robot/needle'] >= 1


def test_loops_pair_friction_that_came_before_its_velocity(tmp_path: Path) -> None:
    """A live viewer may take a friction batch before its velocities: every pair is logged."""
    path = tmp_path / 'loops.rrd'
    rec = rr.RecordingStream(tool.APPLICATION_ID)
    rec.save(path)
    logger = rv.NeedleRerunLogger(rec)
    t = np.arange(1, 201) * 1e-3
    ones = np.ones_like(t)

    def velocity(sl: slice) -> None:
        logger.log_velocity_batch(t[sl], position=t[sl], velocity_fast=ones[sl],
                                  velocity_slow=ones[sl], acceleration=0 * t[sl])

    def friction(sl: slice) -> None:
        logger.log_friction_batch(t[sl], force=ones[sl], bristle_state=0 * t[sl],
                                  contact_length=t[sl], normal_load=ones[sl],
                                  relative_velocity=ones[sl])
    velocity(slice(0, 50))
    friction(slice(0, 120))  # 70 of these before their velocities
    velocity(slice(50, 200))
    friction(slice(120, 200))
    rec.flush()
    rec.disconnect()
    rows, _, _ = read_rows(path)
    assert rows['/friction/force'] == 200
    assert rows['/loops/slow/estimate'] == rows['/loops/fast/estimate'] == 200
