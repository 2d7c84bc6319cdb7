"""Faults of a running demo: every process SIGINTed at once leaves finalised, readable bags.

And a SIGINT whose handler runs at the worst moment of the nodes' main loop (``spin``) still
stops it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from test_pipeline import PARAMS, SIM_TIME

from needle_msgs.msg import CuttingForce

from ros_harness import RosContext, RosProcess, reliable_qos

PKG = 'needle_force_estimator'


def test_sigint_to_every_process_at_once(ros: RosContext, tmp_path: Path) -> None:
    """Ctrl-C in a terminal that runs the whole demo: all process groups get SIGINT together."""
    bag = tmp_path / 'demo'
    params = [*SIM_TIME, '--params-file', str(PARAMS / 'porcine_tissue.yaml')]
    procs = [RosProcess(PKG, 'bag_recorder', ['-o', str(bag), '-e', '^/needle/'],
                        ros_args=SIM_TIME)]
    procs += [RosProcess(PKG, exe, ros_args=params)
              for exe in ('velocity_observer', 'friction_estimator', 'cutting_estimator')]
    node = ros.node('sigint_listener', namespace='needle')
    got: list[CuttingForce] = []
    node.create_subscription(CuttingForce, 'cutting_force', got.append, reliable_qos())
    try:
        assert ros.spin_until(lambda: node.count_publishers('/needle/cutting_force') >= 1
                              and node.count_subscribers('/needle/cutting_force') >= 3, 60.0)
        procs.append(RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *SIM_TIME, '-p', 'preset:=porcine_tissue', '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=2', '-p', 'start_delay:=0.5']))
        # mid-run: estimates flowing into the recorder
        assert ros.spin_until(lambda: len(got) > 300, 90.0), procs[-1].output()[-2000:]
        for proc in procs:
            os.killpg(proc.proc.pid, signal.SIGINT)
        codes = {proc.cmd[3]: proc.proc.wait(timeout=60.0) for proc in procs}
    finally:
        for proc in procs:
            proc.stop()
    logs = {proc.cmd[3]: proc.output() for proc in procs}
    assert all(code == 0 for code in codes.values()), (codes, logs)
    for name, log in logs.items():
        assert 'Traceback' not in log, (name, log[-3000:])
    # the bag is finalised: metadata written, every message readable and counted in it
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = metadata['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    read: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            read[connection.topic] = read.get(connection.topic, 0) + 1
    assert read == {t: n for t, n in counts.items() if n}, (read, counts)
    assert info['message_count'] == sum(read.values())
    for topic in ('/needle/joint_states', '/needle/wrench', '/needle/velocity',
                  '/needle/friction', '/needle/cutting_force'):
        assert read.get(topic, 0) > 100, (topic, read)


#: A node process whose SIGINT handler runs while the main loop's wake-up Future holds its lock:
#: CPython runs a signal handler between two bytecodes of the main thread, and
#: ``spin_until_future_complete`` takes that lock twice a slice (add/remove_done_callback).
#: Here the signal is sent from inside the lock, so its handler runs there every time.
_SIGNAL_IN_FUTURE_LOCK = """
import os, signal, sys
import rclpy.task
from rclpy.node import Node
from needle_common.ros_support import spin

method = sys.argv[1]
original = getattr(rclpy.task.Future, method)
calls = []

def patched(self, callback):
    calls.append(callback)
    if len(calls) == 3:  # a few slices into the loop
        with self._lock:
            os.kill(os.getpid(), signal.SIGINT)
    return original(self, callback)

setattr(rclpy.task.Future, method, patched)
print('exit', spin(lambda: Node('signal_in_lock'), ['signal_in_lock']), flush=True)
"""


@pytest.mark.parametrize('method', ['add_done_callback', 'remove_done_callback'])
def test_sigint_while_the_loop_holds_its_future_lock(method: str) -> None:
    """The handler takes no lock the interrupted code may hold: the node stops, exit code 0."""
    try:
        run = subprocess.run([sys.executable, '-c', _SIGNAL_IN_FUTURE_LOCK, method],
                             capture_output=True, text=True, timeout=30.0)
    except subprocess.TimeoutExpired as exc:  # ~2 s on a busy machine; a deadlock is for ever
        stderr = (exc.stderr or b'').decode(errors='replace')  # type: ignore[union-attr]
        raise AssertionError(f'still running 30 s after its SIGINT:\n{stderr}') from None
    assert (run.returncode, run.stdout) == (0, 'exit 0\n'), run.stderr
