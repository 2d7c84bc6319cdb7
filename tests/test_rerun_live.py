"""``rerun_view`` live against robot_sim + needle_pipeline: a short run saved to a .rrd file.

robot_sim waits for two subscribers of joint_states and wrench (needle_pipeline and rerun_view),
so the recording holds the whole profile from its first sample. The saved file must pass
``rerun rrd verify`` and, read back through Rerun's Python API, hold rows on every time-indexed
entity of `rerun_views.ENTITY_PATHS`, in the numbers the sim published.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader
from test_pipeline import PARAMS, _pipeline_params

from needle_force_estimator import rerun_views as rv

from ros_harness import RosProcess

RERUN = Path(sys.executable).parent / 'rerun'
SIM_ARGS = ['-p', 'use_sim_time:=true', '-p', 'preset:=porcine_tissue',
            '-p', 'profile.depth:=0.03', '-p', 'profile.speed:=0.0254',
            '-p', 'profile.hold_time:=0.5', '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=2', '-p', 'start_delay:=0.5']
#: Upper bound on the whole run; rerun_view is stopped (SIGINT) as soon as the sim is done.
DURATION = 150.0


def _rerun_env() -> dict[str, str]:
    """This process's environment with Rerun analytics off (CI=1, see disable_analytics)."""
    return rv.disable_analytics(dict(os.environ))


def _read(path: Path) -> tuple[dict[str, np.ndarray], set[str]]:
    """Stamp [ns] of every row per time-indexed entity, and the static entity paths."""
    stamps: dict[str, list[np.ndarray]] = {}
    static: set[str] = set()
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        batch = chunk.to_record_batch()
        column = batch.column(batch.schema.names.index(rv.STAMP_TIMELINE)).cast('int64')
        stamps.setdefault(chunk.entity_path, []).append(np.asarray(column.to_pylist()))
    return {p: np.sort(np.concatenate(v)) for p, v in stamps.items()}, static


def test_live_run_is_recorded_on_every_entity(tmp_path: Path) -> None:
    out = tmp_path / 'live.rrd'
    params = _pipeline_params(PARAMS / 'porcine_tissue.yaml', tmp_path)
    env = _rerun_env()
    started = time.monotonic()
    view = RosProcess('needle_force_estimator', 'rerun_view',
                      ['--save', str(out), '--duration', str(DURATION)], env=env, cwd=tmp_path)
    pipeline = RosProcess('needle_force_estimator', 'needle_pipeline',
                          ros_args=['-p', 'use_sim_time:=true', '--params-file', str(params)],
                          env=env)
    procs = [view, pipeline]
    try:
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=SIM_ARGS, env=env)
        procs.append(sim)
        assert sim.wait(timeout=DURATION - 10) == 0, sim.output()
        time.sleep(1.5)  # the last estimates arrive, the node's flush timer runs
        assert view.returncode is None, view.output()
        assert pipeline.returncode is None, pipeline.output()
        assert view.stop(timeout=20.0) == 0, view.output()
    finally:
        for proc in procs:
            proc.stop()
    elapsed = time.monotonic() - started
    sim_log = sim.output()
    assert 'starting with' not in sim_log, sim_log  # did not start before both subscribers
    match = re.search(r'end of profile after ([\d.]+) s simulated .* (\d+) joint samples '
                      r'published', sim_log)
    assert match, sim_log
    sim_seconds, published = float(match.group(1)), int(match.group(2))
    view_log = view.output()
    assert 'no messages on' not in view_log, view_log
    assert out.is_file() and out.stat().st_size > 0, view_log

    result = subprocess.run([str(RERUN), 'rrd', 'verify', str(out)], capture_output=True,
                            text=True, env=env, timeout=180, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'verified without error' in result.stdout + result.stderr

    stamps, static = _read(out)
    missing = sorted(set(rv.ENTITY_PATHS) - set(stamps))
    assert not missing, f'no rows on {missing}; rows: { {p: len(s) for p, s in stamps.items()} }'
    assert set(rv.STATIC_ENTITY_PATHS) <= static, static  # tissue slab estimated from truth
    rows = {p: len(s) for p, s in stamps.items()}

    # Joint states at 1 kHz of sim time. The sim publishes every sample; on a loaded machine
    # (2 cores shared with other test runs) DDS drops some before rerun_view takes them
    # (best effort, and reliable keep_last writers overwrite unacknowledged samples): measured
    # 91-100 % arrive, so the bounds are loose; the rows must still be self-consistent.
    joints = stamps['/joints/needle_insertion']
    assert published >= 0.98 * 1000 * sim_seconds, (published, sim_seconds)
    assert 0.75 * published <= len(joints) <= published, (len(joints), published)
    assert len(np.unique(joints)) == len(joints)
    assert joints[0] <= 0.1e9 and joints[-1] >= (sim_seconds - 0.1) * 1e9, (joints[[0, -1]],
                                                                          sim_seconds)
    for path in rv.JOINT_ENTITY_PATHS:
        assert rows[path] == len(joints), (path, rows[path], len(joints))
    # Wrench and truth at 200 Hz (every fifth step).
    n_wrench = published // 5
    n_truth = rows['/tip_depth/truth']
    assert 0.75 * n_wrench <= n_truth <= n_wrench, (n_truth, n_wrench)
    for path in rv.SOURCE_ENTITIES['sim/truth']:
        assert rows[path] == n_truth, (path, rows[path], n_truth)
    n_meas = rows['/forces/measured']
    assert 0.75 * n_wrench <= n_meas <= n_wrench, (n_meas, n_wrench)
    for path in ('/wrench/force', '/wrench/torque'):
        assert rows[path] == n_meas, (path, rows[path], n_meas)
    # Estimates: velocity and friction per joint state the pipeline got, cutting force per
    # wrench sample; what needle_pipeline loses while it starts up (its sensor queue is the
    # contract's small one) is its own, so only a lower bound of half the run.
    n_velocity = rows['/velocity/fast']
    assert 0.5 * published <= n_velocity <= published, (n_velocity, published)
    for path in rv.SOURCE_ENTITIES['velocity']:
        assert rows[path] == n_velocity, (path, rows[path], n_velocity)
    n_friction = rows['/friction/force']
    assert 0.5 * published <= n_friction <= published, (n_friction, published)
    for path in rv.SOURCE_ENTITIES['friction']:
        if not path.startswith('/loops/'):
            assert rows[path] == n_friction, (path, rows[path], n_friction)
    for path in ('/loops/slow/estimate', '/loops/fast/estimate'):  # friction with its velocity
        assert 0.9 * n_friction <= rows[path] <= n_friction, (path, rows[path], n_friction)
    n_cutting = rows['/forces/estimate/cutting']
    assert 0.5 * n_wrench <= n_cutting <= n_wrench, (n_cutting, n_wrench)
    for path in rv.SOURCE_ENTITIES['cutting_force']:
        if path != '/forces/punctures':
            assert rows[path] == n_cutting, (path, rows[path], n_cutting)
    assert 1 <= rows['/forces/punctures'] <= 5, rows['/forces/punctures']
    # 3D robot: joint states downsampled to 50 Hz of stamp; events: a few phase changes.
    n_robot = len(np.unique(np.floor(joints * 1e-9 * 50.0)))
    for path in ('/robot/needle', '/robot/tip', '/robot/axial_force'):
        assert rows[path] == n_robot, (path, rows[path], n_robot)
    assert 4 <= rows['/events'] <= 100, rows['/events']
    print(f'live run: {sim_seconds:.2f} s simulated, {published} joint samples, '
          f'{sum(rows.values())} rows, {elapsed:.1f} s wall')
