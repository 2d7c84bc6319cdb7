"""``/diagnostics`` of running nodes, and the pipeline through a restart of velocity_observer."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from test_pipeline import PARAMS, PORCINE, SIM_TIME

from needle_msgs.msg import CuttingForce, InsertionTruth, VelocityEstimate

import accounting
from ros_harness import RosContext, RosProcess, reliable_qos

PKG = 'needle_force_estimator'
FAST_DIAGNOSTICS = ['-p', 'diagnostics.period:=0.2', '-p', 'diagnostics.timeout_warn:=0.5',
                    '-p', 'diagnostics.timeout_error:=2.0']


OUTAGE = 1.0  # [s] how long velocity_observer stays down in the restart test


def _seconds(stamp: tuple[int, int]) -> float:
    return stamp[0] + stamp[1] * 1e-9


def _statuses(arrays: list[DiagnosticArray], name: str) -> list[DiagnosticStatus]:
    return [status for array in arrays for status in array.status if status.name == name]


def _value(status: DiagnosticStatus, key: str) -> str:
    return next(kv.value for kv in status.values if kv.key == key)


def test_diagnostics_while_running_and_after_the_input_stops(ros: RosContext) -> None:
    node = ros.node('diagnostics_listener')
    arrays: list[DiagnosticArray] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', arrays.append, reliable_qos())
    pipeline = RosProcess(PKG, 'needle_pipeline', ros_args=[
        *SIM_TIME, *FAST_DIAGNOSTICS, '--params-file', str(PARAMS / 'porcine_tissue.yaml')])
    procs = [pipeline]
    joints = '/needle/needle_pipeline: input joint_states'
    try:
        # before any input: WARN, nothing received yet
        assert ros.spin_until(lambda: _statuses(arrays, joints), 60.0), pipeline.output()
        first = _statuses(arrays, joints)[0]
        assert first.level == DiagnosticStatus.WARN, first
        assert first.message == 'no sample received yet'
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *SIM_TIME, *PORCINE, *FAST_DIAGNOSTICS, '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=1', '-p', 'start_delay:=0.5'])
        procs.append(sim)
        # while the robot runs: the input is received, at about its rate
        assert ros.spin_until(lambda: any(s.message == 'receiving'
                                          for s in _statuses(arrays, joints)), 60.0)
        ros.spin_until(lambda: sim.returncode is not None, 120.0)
        assert sim.returncode == 0, sim.output()
        running = [s for s in _statuses(arrays, joints) if s.message == 'receiving']
        # robot_sim reports too: what it published, its schedule
        sim_status = _statuses(arrays, '/needle/robot_sim')
        assert sim_status, sorted({st.name for a in arrays for st in a.status})
        assert int(_value(sim_status[-1], 'joint samples published')) > 0
        rates = [float(_value(s, 'rate [Hz]')) for s in running]
        assert max(rates) > 300.0, rates  # 1 kHz of sim time, real time (a busy core slows it)
        assert abs(float(_value(running[-1], 'nominal rate [Hz]')) - 1000.0) < 1.0
        n_before = len(arrays)
        # the input stops: WARN after timeout_warn, ERROR after timeout_error
        assert ros.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR
                                          for s in _statuses(arrays[n_before:], joints)), 30.0)
        after = _statuses(arrays[n_before:], joints)
        assert any(s.level == DiagnosticStatus.WARN and s.message.startswith('no input for')
                   for s in after), [(s.level, s.message) for s in after]
        error = next(s for s in after if s.level == DiagnosticStatus.ERROR)
        assert error.message.startswith('no input for')
        # the node's own status carries the worst input level and its drop account
        own = _statuses(arrays[n_before:], '/needle/needle_pipeline')
        assert own and own[-1].level == DiagnosticStatus.ERROR
        assert _value(own[-1], 'dropped (total)').isdigit()
        assert pipeline.returncode is None, pipeline.output()
    finally:
        for proc in procs:
            proc.stop()


def test_pipeline_recovers_from_an_observer_restart(ros: RosContext) -> None:
    """Stop velocity_observer mid-run and start it again: stale meanwhile, then back on truth.

    The bound: from the first cutting estimate that is not stale after the restart, at most
    400 wrench samples (2 s: the slow observer settles, 001's a1s = 9 -> ~0.5 s) until the tip
    force is back within its normal error against the truth.
    """
    node = ros.node('restart_listener', namespace='needle')
    cutting: dict[tuple[int, int], CuttingForce] = {}
    truth: dict[tuple[int, int], InsertionTruth] = {}
    arrays: list[DiagnosticArray] = []
    velocity_stamps: list[tuple[int, int]] = []

    def key(msg):
        return msg.header.stamp.sec, msg.header.stamp.nanosec
    node.create_subscription(CuttingForce, 'cutting_force',
                             lambda m: cutting.__setitem__(key(m), m), reliable_qos(50000))
    node.create_subscription(InsertionTruth, 'sim/truth',
                             lambda m: truth.__setitem__(key(m), m), reliable_qos(50000))
    node.create_subscription(DiagnosticArray, '/diagnostics', arrays.append, reliable_qos())
    node.create_subscription(VelocityEstimate, 'velocity',
                             lambda m: velocity_stamps.append(key(m)), reliable_qos(50000))
    params = [*SIM_TIME, *FAST_DIAGNOSTICS, '--params-file', str(PARAMS / 'porcine_tissue.yaml')]
    procs = {exe: RosProcess(PKG, exe, ros_args=params)
             for exe in ('velocity_observer', 'friction_estimator', 'cutting_estimator')}
    restarted = None
    try:
        assert ros.spin_until(lambda: all(node.count_publishers(f'/needle/{topic}') >= 1
                                          for topic in ('velocity', 'friction',
                                                        'cutting_force')), 60.0)
        # a slow, deep insertion: long enough for the restart to happen while cutting (no
        # retraction: nothing after the cutting is scored)
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *SIM_TIME, '-p', 'preset:=porcine_tissue', '-p', 'profile.depth:=0.1',
            '-p', 'profile.speed:=0.005', '-p', 'profile.hold_time:=0.5',
            '-p', 'profile.retract:=false',
            '-p', 'real_time_factor:=1.0', '-p', 'wait_for_subscribers:=1',
            '-p', 'start_delay:=0.5'])
        procs['robot_sim'] = sim
        # stop the observer once the needle has been cutting for half a second
        assert ros.spin_until(lambda: sum(m.phase == CuttingForce.PHASE_CUTTING
                                          for m in truth.values()) > 100, 90.0)
        # stopped as Ctrl-C stops it: a SIGKILLed participant once left the restarted observer
        # matched to the robot's joint_states on the graph but receiving none of them for the
        # 47 s left of the run (its closing line: 0 joint_states received)
        procs['velocity_observer'].stop()
        friction_input = '/needle/friction_estimator: input velocity'
        n_before = len(arrays)
        assert ros.spin_until(lambda: any(s.level != DiagnosticStatus.OK for s in _statuses(
            arrays[n_before:], friction_input)), 30.0)
        # the killed observer's last estimate: once this listener has read the truth well past
        # it (on a busy core this listener ran 1.2 s behind the robot when it killed; with both
        # cores busy a run of the suite once timed out here after 30 s, cause not recorded:
        # the waits end as soon as the condition holds, so their bound is generous and a
        # failure says where the robot and this listener were)
        def progress() -> str:
            return (f'truth read to {_seconds(max(truth)):.3f} s, last velocity '
                    f'{_seconds(max(velocity_stamps)):.3f} s, robot_sim returncode '
                    f'{sim.returncode}:\n{sim.output()[-2000:]}')
        assert ros.spin_until(lambda: _seconds(max(truth)) > _seconds(max(velocity_stamps))
                              + 0.5, 120.0), progress()
        last = _seconds(max(velocity_stamps))
        # down for at least OUTAGE s of simulated time, however fast the node starts again
        # (0.4 s since its kernels are compiled ahead of time: the outage was once only that)
        assert ros.spin_until(lambda: _seconds(max(truth)) > last + OUTAGE, 120.0), progress()
        restarted = RosProcess(PKG, 'velocity_observer', ros_args=params)
        ros.spin_until(lambda: sim.returncode is not None, 180.0)
        assert sim.returncode == 0, sim.output()
        ros.spin_until(lambda: max(truth) in cutting, 10.0)
    finally:
        for proc in [*procs.values(), *([restarted] if restarted else [])]:
            proc.stop()
    keys = sorted(cutting.keys() & truth.keys())
    t = np.array([_seconds(k) for k in keys])
    stale = np.array([cutting[k].estimate_stale for k in keys])
    error = np.array([cutting[k].cutting_force - truth[k].cutting_force - truth[k].puncture_force
                      for k in keys])
    cut = np.array([truth[k].phase == CuttingForce.PHASE_CUTTING for k in keys])
    # the outage is flagged: one unbroken run of stale cutting estimates covers it, from shortly
    # after the first observer's last estimate until the restarted one's estimates reach
    # cutting_estimator: not before it was started (OUTAGE after the last estimate), and
    # within its start-up and DDS matching (a bound for liveness only: the first fresh
    # estimate came 1.5-3.2 s after the respawn on a quiet machine, up to 4.4 s with a core
    # busy; this listener matched the new node up to 2.9 s later still).
    edges = np.flatnonzero(np.diff(np.concatenate(([0], stale.astype(np.int8), [0]))))
    runs = edges.reshape(-1, 2)  # [first, one past the last] of each stale run
    assert runs.size, 'no cutting estimate was flagged stale'
    # the outage's run is the one that holds the middle of the outage (the observer was down
    # then for certain); not the longest: a busy core can flag a longer run of estimates held
    # past max_wait later in the run (seen under load: a run from 28.4 s, the outage at 11.1 s)
    middle = int(np.searchsorted(t, last + 0.5 * OUTAGE))
    assert middle < t.size and stale[middle], ('not stale in the outage', last, runs)
    begin, stop = next((int(b), int(e)) for b, e in runs if b <= middle < e)
    end = stop - 1
    assert stop - begin > 50, (stop - begin, last)
    assert t[begin] <= last + 1.5, (t[begin], last)
    assert last + OUTAGE - 0.01 <= t[end] <= last + OUTAGE + 8.0, (t[end], last)
    # normal error while cutting before the kill; back within it 400 wrench samples (2 s)
    # after the first fresh estimate; estimates flagged stale (held past max_wait on a busy
    # core) not scored
    before = cut & (t < last) & ~stale
    normal = np.sqrt(np.mean(error[before] ** 2))
    assert before.sum() > 50 and normal < 0.3, (before.sum(), normal)
    back = cut & (t > t[end] + 400 * 0.005) & ~stale
    assert back.sum() > 60, (back.sum(), t[end], t[cut][[0, -1]])
    recovered = np.sqrt(np.mean(error[back] ** 2))
    assert recovered < max(2.0 * normal, 0.3), (recovered, normal)
    # friction_estimator accounted for the outage of its input as a pause
    account = accounting.inputs(procs['friction_estimator'].output())
    assert 'velocity' in account, procs['friction_estimator'].output()[-2000:]
    print(f'restart: last estimate {last:.2f} s, stale '
          f'{t[begin]:.2f}-{t[end]:.2f} s ({stop - begin} cutting samples), '
          f'normal RMSE {normal:.3f} N ({before.sum()} samples), after recovery '
          f'{recovered:.3f} N ({back.sum()})')
