"""``rerun_view`` live against robot_sim + needle_pipeline: a short run saved to a .rrd file.

robot_sim waits for two subscribers of joint_states and wrench (needle_pipeline and rerun_view),
so the recording holds the whole profile from its first sample. The saved file must pass
``rerun rrd verify`` and, read back through Rerun's Python API, hold rows on every time-indexed
entity of `rerun_entities.ENTITY_PATHS`, exactly as many as rerun_view says it received per topic;
what it received plus what it counts missing (stamp gaps) spans the run. Best-effort delivery
may drop samples on a loaded machine, so the bounds on received against published are loose.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rerun.chunk import RrdReader
from test_pipeline import PARAMS

from needle_force_estimator.rerun import analytics
from needle_force_estimator.rerun import blueprint as rb
from needle_force_estimator.rerun import entities as ent

import accounting
from ros_harness import RosContext, RosProcess, reliable_qos

sys.path.append(str(Path(__file__).resolve().parents[1] / 'src' / 'needle_force_estimator'
                       / 'test'))
from rerun_fixtures import read_blueprint  # noqa: E402

RERUN = Path(sys.executable).parent / 'rerun'
SIM_ARGS = ['-p', 'use_sim_time:=true', '-p', 'preset:=porcine_tissue',
            '-p', 'profile.depth:=0.03', '-p', 'profile.speed:=0.0254',
            '-p', 'profile.hold_time:=0.5', '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=2', '-p', 'start_delay:=0.5']
#: Upper bound on the whole run; rerun_view is stopped (SIGINT) as soon as the sim is done.
DURATION = 150.0
SUMMARY = re.compile(r'rerun_view: /needle/(\S+): (\d+) received, (\d+) missing '
                     r'\(stamp gaps(?: at (\d+) Hz)?\), (\d+) repeated stamps')


def _rerun_env() -> dict[str, str]:
    """This process's environment with Rerun analytics off (CI=1, see disable_analytics)."""
    return analytics.disable_analytics(dict(os.environ))


def _read(path: Path) -> tuple[dict[str, np.ndarray], set[str]]:
    """Stamp [ns] of every row per time-indexed entity, and the static entity paths."""
    stamps: dict[str, list[np.ndarray]] = {}
    static: set[str] = set()
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        batch = chunk.to_record_batch()
        column = batch.column(batch.schema.names.index(ent.STAMP_TIMELINE)).cast('int64')
        stamps.setdefault(chunk.entity_path, []).append(np.asarray(column.to_pylist()))
    return {p: np.sort(np.concatenate(v)) for p, v in stamps.items()}, static


def _summary(view_log: str) -> dict[str, tuple[int, int, int]]:
    """rerun_view's closing lines: topic -> (received, missing, repeated)."""
    return {m.group(1): (int(m.group(2)), int(m.group(3)), int(m.group(5)))
            for m in SUMMARY.finditer(view_log)}


def _span(stamps_ns: np.ndarray, rate: float) -> int:
    """Samples at ``rate`` [Hz] from the first to the last stamp, both included."""
    return int(round((stamps_ns[-1] - stamps_ns[0]) * 1e-9 * rate)) + 1


def test_live_run_is_recorded_on_every_entity(tmp_path: Path) -> None:
    from needle_msgs.msg import CuttingForce, VelocityEstimate

    out = tmp_path / 'live.rrd'
    params = PARAMS / 'porcine_tissue.yaml'  # needle_pipeline takes the node file as it is
    env = _rerun_env()
    started = time.monotonic()
    last: dict[str, float] = {'cutting_force': -1.0, 'velocity': -1.0}

    def latest(topic: str) -> Any:
        def take(msg: Any) -> None:
            last[topic] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        return take

    with RosContext() as ros:
        # The test watches the estimate topics only: robot_sim counts the subscribers of
        # joint_states and wrench, which must be needle_pipeline and rerun_view.
        watcher = ros.node('watch_estimates', namespace='/needle')
        watcher.create_subscription(CuttingForce, 'cutting_force', latest('cutting_force'),
                                    reliable_qos())
        watcher.create_subscription(VelocityEstimate, 'velocity', latest('velocity'),
                                    reliable_qos())
        view = RosProcess('needle_force_estimator', 'rerun_view',
                          ['--save', str(out), '--duration', str(DURATION)], env=env,
                          cwd=tmp_path)
        pipeline = RosProcess('needle_force_estimator', 'needle_pipeline',
                              ros_args=['-p', 'use_sim_time:=true', '--params-file',
                                        str(params)], env=env)
        procs = [view, pipeline]
        try:
            # rerun_view (and this watcher) see needle_pipeline's estimate publishers before
            # the robot starts: estimates are volatile, what goes out before the match is not
            # delivered (a fresh clone's first start is slow)
            wanted = {'velocity': 2, 'friction': 1, 'cutting_force': 2}
            assert ros.spin_until(lambda: all(
                watcher.count_publishers(f'/needle/{topic}') >= 1
                and watcher.count_subscribers(f'/needle/{topic}') >= n
                for topic, n in wanted.items()), 90.0), view.output() + pipeline.output()
            sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=SIM_ARGS, env=env)
            procs.append(sim)
            assert ros.spin_until(lambda: sim.returncode is not None, DURATION - 10), (
                sim.output())
            assert sim.returncode == 0, sim.output()
            match = re.search(r'end of profile after ([\d.]+) s simulated .* (\d+) joint '
                              r'samples published', sim.output())
            assert match, sim.output()
            sim_seconds, published = float(match.group(1)), int(match.group(2))
            # The pipeline's last estimates (of the last joint and wrench samples) are out, so
            # they are in rerun_view's subscription queues: it drains them when it stops.
            assert ros.spin_until(lambda: last['velocity'] >= sim_seconds - 0.0015
                                  and last['cutting_force'] >= sim_seconds - 0.0055,
                                  timeout=30.0), (last, sim_seconds, pipeline.output())
            assert view.returncode is None, view.output()
            assert pipeline.returncode is None, pipeline.output()
            assert view.stop(timeout=30.0) == 0, view.output()
        finally:
            for proc in procs:
                proc.stop()
    elapsed = time.monotonic() - started
    sim_log = sim.output()
    assert 'starting with' not in sim_log, sim_log  # did not start before both subscribers
    view_log = view.output()
    assert 'no messages on' not in view_log, view_log
    summary = _summary(view_log)
    assert set(summary) == {'joint_states', 'wrench', 'velocity', 'friction', 'cutting_force',
                            'sim/truth'}, view_log
    assert out.is_file() and out.stat().st_size > 0, view_log

    result = subprocess.run([str(RERUN), 'rrd', 'verify', str(out)], capture_output=True,
                            text=True, env=env, timeout=180, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'verified without error' in result.stdout + result.stderr

    # the same blueprint as the bags' (rerun_blueprint.build_blueprint), every view in it
    assert set(read_blueprint(out)['views']) == set(rb.VIEWS)
    stamps, static = _read(out)
    # needle_pipeline's own account of its inputs (a starved pipeline loses some: counted)
    own = accounting.inputs(pipeline.output())
    assert 'joint_states' in own, pipeline.output()[-2000:]
    pipeline_lost = own['joint_states'].lost / max(1, sum(own['joint_states']))
    # estimates the pipeline lost, or that never reached rerun_view, may hold the puncture
    degraded = pipeline_lost > 0.01 or summary['cutting_force'][0] < 0.99 * (published // 5)
    commanded = {p for source in ent.OPTIONAL_SOURCES for p in ent.SOURCE_ENTITIES[source]}
    missing = sorted(set(ent.ENTITY_PATHS) - set(stamps) - commanded  # a profile, no commands
                     - ({'/forces/punctures'} if degraded else set()))
    assert not missing, (f'no rows on {missing}; rows: { {p: len(s) for p, s in stamps.items()} }'
                         f'\nneedle_pipeline: {pipeline.output()[-3000:]}')
    assert set(ent.STATIC_ENTITY_PATHS) <= static, static  # tissue slab estimated from truth
    rows = {p: len(s) for p, s in stamps.items()}

    # Every message rerun_view says it received is in the recording, on every entity of its
    # topic; received + missing (stamp gaps) covers the stamps from the first to the last.
    rates = {'joint_states': 1000.0, 'velocity': 1000.0, 'friction': 1000.0, 'wrench': 200.0,
             'cutting_force': 200.0, 'sim/truth': 200.0}
    firsts = {'joint_states': '/joints/needle_insertion', 'wrench': '/forces/measured',
              'velocity': '/velocity/fast', 'friction': '/friction/force',
              'cutting_force': '/forces/estimate/cutting', 'sim/truth': '/tip_depth/truth'}
    for topic, (received, lost, repeated) in summary.items():
        entity = firsts[topic]
        assert rows[entity] == received, (topic, rows[entity], summary[topic])
        assert repeated == 0, (topic, summary[topic])
        assert len(np.unique(stamps[entity])) == received, topic
        assert received + lost == _span(stamps[entity], rates[topic]), (topic, summary[topic])
        for path in ent.SOURCE_ENTITIES[topic]:
            if path.startswith(('/robot/', '/loops/')) or path in ent.EVENT_ENTITY_PATHS:
                continue
            assert rows[path] == received, (path, rows[path], received)

    # Joint states at 1 kHz of sim time, wrench and truth every fifth step: rerun_view keeps
    # up, what DDS delivers (best effort) on a loaded machine is most of it.
    joints = stamps['/joints/needle_insertion']
    assert published >= 0.98 * 1000 * sim_seconds, (published, sim_seconds)
    assert 0.75 * published <= len(joints) <= published, (summary, published)
    assert joints[0] <= 0.1e9 and joints[-1] >= (sim_seconds - 0.1) * 1e9, (joints[[0, -1]],
                                                                          sim_seconds)
    n_wrench = published // 5
    for topic in ('wrench', 'sim/truth'):
        assert 0.75 * n_wrench <= summary[topic][0] <= n_wrench + 1, (topic, summary, n_wrench)
    # Estimates: velocity and friction per joint state the pipeline got, cutting force per
    # wrench sample. What needle_pipeline loses is its own (measured: 2812 of 5264 with one
    # core busy and the screenshot script running; rerun_view counted the other 2452 as
    # stamp gaps), so only a loose lower bound.
    for topic in ('velocity', 'friction'):
        assert 0.3 * published <= summary[topic][0] <= published, (topic, summary, published)
    assert 0.3 * n_wrench <= summary['cutting_force'][0] <= n_wrench + 1, (summary, n_wrench)
    n_friction = rows['/friction/force']
    for path in ('/loops/slow/estimate', '/loops/fast/estimate'):  # friction with its velocity
        assert 0.9 * n_friction <= rows[path] <= n_friction, (path, rows[path], n_friction)
    # the puncture is detected when the pipeline had its inputs around it
    punctures = rows.get('/forces/punctures', 0)
    assert (0 if degraded else 1) <= punctures <= 5, (punctures, own, summary)
    # 3D robot: joint states downsampled to 50 Hz of stamp; events: a few phase changes.
    n_robot = len(np.unique(np.floor(joints * 1e-9 * 50.0)))
    for path in ent.ROBOT_ENTITY_PATHS:
        assert rows[path] == n_robot, (path, rows[path], n_robot)
    events = rows['/events/estimate'] + rows['/events/truth']
    assert 4 <= events <= 100, events
    print(f'live run: {sim_seconds:.2f} s simulated, {published} joint samples published, '
          f'rerun_view: {summary}; {sum(rows.values())} rows, {elapsed:.1f} s wall')
