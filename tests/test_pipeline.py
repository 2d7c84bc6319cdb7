"""The estimators against robot_sim, launch-free: separate processes and needle_pipeline."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter

from needle_msgs.msg import CuttingForce, FrictionEstimate, InsertionTruth, VelocityEstimate

import accounting
from ros_harness import ROOT, RosContext, RosProcess, reliable_qos

PARAMS = ROOT / 'install/needle_force_estimator/share/needle_force_estimator/config'
SIM_TIME = ['-p', 'use_sim_time:=true']
PORCINE = ['-p', 'preset:=porcine_tissue', '-p', 'profile.depth:=0.04',
           '-p', 'profile.speed:=0.0127', '-p', 'profile.hold_time:=0.5']


def _key(msg) -> tuple[int, int]:
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def run_pipeline(ros: RosContext, stages: list[str], sim_args: list[str], params: Path,
                 timeout: float = 120.0) -> dict[str, dict]:
    """Start the estimator stages and robot_sim; collect estimates and truth by stamp.

    Also returned, under ``'logs'``, each process's output by executable name (the nodes'
    summary lines account for their inputs, see ``accounting``).
    """
    node = ros.node('pipeline_listener', namespace='needle')
    got: dict[str, dict] = {name: {} for name in ('velocity', 'friction', 'cutting_force',
                                                  'sim/truth')}
    types = {'velocity': VelocityEstimate, 'friction': FrictionEstimate,
             'cutting_force': CuttingForce, 'sim/truth': InsertionTruth}
    for topic, cls in types.items():
        node.create_subscription(cls, topic, lambda m, t=topic: got[t].__setitem__(_key(m), m),
                                 reliable_qos(50000))
    procs = [RosProcess('needle_force_estimator', exe,
                        ros_args=[*SIM_TIME, '--params-file', str(params)]) for exe in stages]
    try:
        # the estimators' publishers are matched with this listener before the robot starts
        # (the robot only waits for its own subscribers)
        ready = ros.spin_until(lambda: all(node.count_publishers(f'/needle/{topic}') >= 1
                                           for topic in ('velocity', 'friction',
                                                         'cutting_force')), 60.0)
        assert ready, '\n'.join(p.output()[-1000:] for p in procs)
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *SIM_TIME, *sim_args, '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=1', '-p', 'start_delay:=0.5'])
        procs.append(sim)
        ros.spin_until(lambda: sim.returncode is not None, timeout)
        assert sim.returncode == 0, sim.output()
        # the last estimates arrive: the listener has the cutting estimate of the last wrench
        # sample the estimators received, or nothing more comes for a while
        last_truth = max(got['sim/truth'], default=None)
        counts = [-1]

        def settled() -> bool:
            if last_truth in got['cutting_force']:
                return True
            counts.append(sum(len(v) for v in got.values()))
            return len(counts) > 40 and counts[-1] == counts[-40]  # 2 s without a message
        ros.spin_until(settled, 30.0)
        for proc in procs[:-1]:
            assert proc.returncode is None, proc.output()
    finally:
        for proc in procs:
            proc.stop()
    got['logs'] = {proc.cmd[3]: proc.output() for proc in procs}
    return got


def _paired(got: dict[str, dict], topic: str, field: str, truth_field: str):
    keys = sorted(got[topic].keys() & got['sim/truth'].keys())
    est = np.array([getattr(got[topic][k], field) for k in keys])
    true = np.array([getattr(got['sim/truth'][k], truth_field) for k in keys])
    phase = np.array([got['sim/truth'][k].phase for k in keys])
    return est, true, phase


def check_accounts(got: dict[str, dict]) -> None:
    """Every sensor sample robot_sim published was received or counted as lost by each node."""
    logs = got['logs']
    _, published = accounting.sim_published(logs['robot_sim'])
    wanted = {'velocity_observer': {'joint_states': published},
              'cutting_estimator': {'wrench': published // 5},
              'needle_pipeline': {'joint_states': published, 'wrench': published // 5}}
    checked = 0
    for exe, topics in wanted.items():
        if exe not in logs:
            continue
        accounts = accounting.inputs(logs[exe])
        for topic, n in topics.items():
            assert topic in accounts, (exe, logs[exe][-2000:])
            accounting.check_closes(accounts[topic], n, f'{exe} {topic}')
            checked += 1
    assert checked >= 2, list(logs)


def check_cutting(got: dict[str, dict]) -> None:
    check_accounts(got)
    n_truth = len(got['sim/truth'])
    # Best-effort inputs may lose samples on a busy machine (counted: check_accounts); the
    # estimate quality is judged on what arrived, which must be most of the run.
    assert len(got['cutting_force']) >= 0.5 * n_truth, (len(got['cutting_force']), n_truth)
    assert len(got['velocity']) >= 0.5 * 5 * n_truth
    est, true, phase = _paired(got, 'cutting_force', 'cutting_force', 'cutting_force')
    cutting = phase == CuttingForce.PHASE_CUTTING
    assert cutting.sum() > 100
    # during cutting the estimate follows the truth (004: ~0.91 N deep in porcine tissue)
    error = est[cutting] - true[cutting]
    assert np.sqrt(np.mean(error ** 2)) < 0.25, np.sqrt(np.mean(error ** 2))
    assert abs(np.median(est[cutting]) - np.median(true[cutting])) < 0.15
    # while retracting there is friction only: the cutting estimate is near zero
    retracting = phase == CuttingForce.PHASE_RETRACTING
    assert retracting.sum() > 100
    assert abs(np.median(est[retracting])) < 0.1, np.median(est[retracting])
    inter, inter_true, _ = _paired(got, 'cutting_force', 'interaction_force',
                                   'interaction_force')
    assert np.sqrt(np.mean((inter - inter_true) ** 2)) < 0.02


@pytest.mark.parametrize('stages', [
    ['velocity_observer', 'friction_estimator', 'cutting_estimator'], ['needle_pipeline']],
    ids=['separate-processes', 'needle_pipeline'])
def test_cutting_force_follows_truth(ros: RosContext, stages: list[str], tmp_path: Path) -> None:
    # needle_pipeline takes the separate nodes' file as it is
    check_cutting(run_pipeline(ros, stages, PORCINE, PARAMS / 'porcine_tissue.yaml'))



def test_friction_follows_truth_on_identification(ros: RosContext) -> None:
    """002's identification set-up (needle through the slab, fixed contact length)."""
    got = run_pipeline(ros, ['velocity_observer', 'friction_estimator', 'cutting_estimator'],
                       ['-p', 'preset:=gellan_a_needle_a', '-p', 'profile.frequency:=0.2',
                        '-p', 'profile.amplitude:=0.01', '-p', 'profile.cycles:=1.0'],
                       PARAMS / 'paper_case1.yaml')
    est, true, _ = _paired(got, 'friction', 'force', 'friction_force')
    speed, _, _ = _paired(got, 'friction', 'relative_velocity', 'needle_velocity')
    check_accounts(got)
    moving = np.flatnonzero(np.abs(speed) > 1e-3)
    window = slice(moving[0], moving[-1] + 1)  # the sinusoid, not the rest after it
    est, true = est[window], true[window]
    # 5 s of sinusoid at 200 Hz of truth: 1000 pairs when nothing is lost on the way
    assert est.size > 500, est.size
    rmse = np.sqrt(np.mean((est - true) ** 2))
    # 002 Table 5: Model III-B identification RMSE 13.3-28.1 mN against measurements; the
    # simulated tissue is richer than the model (distributed bristles on a Stribeck curve,
    # tissue motion) and the observer lags 40 ms: measured here ~90 mN on a 1-2 N loop
    assert rmse < 0.15, rmse
    assert np.corrcoef(est, true)[0, 1] > 0.95


def test_physical_values_alone_learn_that_the_slab_does_not_move(ros: RosContext) -> None:
    """needle_pipeline with the friction values only (no tissue state) on a slab that stays.

    The tissue bank's leading hypothesis becomes the rigid tissue's model (or the stiffest
    tissue state) from the samples where the tip is through the far face, and the node says
    so; the papers' estimator (the fallback) is ~10x worse there.
    """
    got = run_pipeline(ros, ['needle_pipeline'],
                       ['-p', 'preset:=gellan_a_needle_a', '-p', 'tissue.stiffness:=100000.0',
                        '-p', 'profile.frequency:=0.2', '-p', 'profile.amplitude:=0.01',
                        '-p', 'profile.cycles:=1.0'],
                       ROOT / 'bags' / 'physical_case1.yaml')
    check_accounts(got)
    log = got['logs']['needle_pipeline']
    # the last model it says it took: the rigid tissue's, or the stiffest tissue state (30 kN/m,
    # 30 um under 1 N), which fits a slab that does not move as well
    said = re.findall(r'tissue estimate at [0-9.]+ s: leading (the .*?) at weight', log)
    assert said and (said[-1].startswith("the rigid tissue's model")
                     or 'tissue_stiffness: 30000,' in said[-1]), log[-3000:]
    est, true, _ = _paired(got, 'cutting_force', 'friction_force', 'friction_force')
    speed, _, _ = _paired(got, 'friction', 'relative_velocity', 'needle_velocity')
    assert est.size > 500, est.size
    rmse = np.sqrt(np.mean((est - true) ** 2))
    print(f'rigid slab, physical values alone, live: friction RMSE {1e3 * rmse:.1f} mN '
          f'({est.size} wrench samples)')
    assert rmse < 0.06, rmse


def test_bad_parameters_are_refused_and_kept(ros: RosContext) -> None:
    from needle_force_estimator.ros.friction_node import FrictionEstimatorNode
    from needle_force_estimator.ros.observer_node import VelocityObserverNode
    observer = ros.add(VelocityObserverNode(context=ros.context))
    result = observer.set_parameters([Parameter('slow_gains', value=[9.0, -1.0])])[0]
    assert not result.successful
    assert 'slow_gains' in result.reason and '-1.0' in result.reason
    assert 'Hurwitz' in result.reason
    assert list(observer.get_parameter('slow_gains').value) == [9.0, 20.25]
    friction = ros.add(FrictionEstimatorNode(context=ros.context))
    result = friction.set_parameters([Parameter('model', value='IV')])[0]
    assert not result.successful and 'model' in result.reason and 'IV' in result.reason
    assert friction.get_parameter('model').value == 'III-B'
    result = friction.set_parameters([Parameter('sigma0', value=-5.0)])[0]
    assert not result.successful and 'sigma0' in result.reason
    ok = friction.set_parameters([Parameter('model', value='II')])[0]
    assert ok.successful and friction.stage.config.model == 'II'


def test_tare_service(ros: RosContext) -> None:
    from std_srvs.srv import Trigger

    from needle_force_estimator.ros.cutting_node import CuttingEstimatorNode
    node = ros.add(CuttingEstimatorNode(context=ros.context,
                                        parameter_overrides=[Parameter('tare_samples',
                                                                       value=20)]))
    client = ros.node('tare_client').create_client(Trigger, '/needle/cutting_estimator/tare')
    assert ros.spin_until(client.service_is_ready, 10.0)
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done, 10.0)
    assert future.result().success
    assert '20 samples' in future.result().message
    assert node.stage.estimator.tare_pending


@pytest.mark.parametrize('stages', [
    ['velocity_observer', 'friction_estimator', 'cutting_estimator'], ['needle_pipeline']],
    ids=['separate-processes', 'needle_pipeline'])
def test_a_spinning_needle(ros: RosContext, stages: list[str], tmp_path: Path) -> None:
    """robot_sim spinning the 18 G needle at 2 rev/s; the estimators given its radius.

    friction_estimator takes the rotation from joint_states (needle_pipeline from the same
    message): the friction estimates carry omega r and the friction torque, which follows the
    truth's.
    """
    import yaml

    radius = 0.635e-3  # the porcine preset's needle: 1.27 mm outer diameter
    preset = yaml.safe_load((PARAMS / 'porcine_tissue.yaml').read_text())
    preset['/**/friction_estimator']['ros__parameters']['needle_radius'] = radius
    params = tmp_path / 'spinning.yaml'
    params.write_text(yaml.safe_dump(preset))
    got = run_pipeline(ros, stages, [*PORCINE, '-p', 'profile.spin:=constant',
                                     '-p', f'profile.spin_rate:={4.0 * np.pi!r}'], params)
    check_accounts(got)
    torque, true_torque, phase = _paired(got, 'friction', 'friction_torque', 'friction_torque')
    spin, _, _ = _paired(got, 'friction', 'spin_velocity', 'needle_spin_rate')
    inside = (phase == CuttingForce.PHASE_CUTTING) | (phase == CuttingForce.PHASE_RETRACTING)
    assert inside.sum() > 100
    assert np.median(spin[inside]) == pytest.approx(4.0 * np.pi * radius, rel=0.01)
    # the friction, so its torque, starts at the detected puncture (after the true one)
    contact = inside & (torque != 0.0)
    assert contact.sum() > 0.9 * inside.sum()
    error = np.sqrt(np.mean((torque[contact] - true_torque[contact]) ** 2))
    scale = np.sqrt(np.mean(true_torque[contact] ** 2))
    assert error < 0.3 * scale, (error, scale)
    assert np.corrcoef(torque[contact], true_torque[contact])[0, 1] > 0.9
