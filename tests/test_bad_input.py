"""Bad files: every bag tool answers a user's mistake with one clear line, never a traceback.

Cases (issue on reliability): a missing path, a directory that is not a bag, a truncated
``.mcap`` (cut mid-chunk), an empty bag, a bag whose joint states lack the configured joint, a
bag with only message types unknown here. Where nothing useful can be done the exit code is 2.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ros_harness import ROOT

REFERENCE = ROOT / 'bags' / 'insert_12mm_s'
TOOLS = {
    'process_bag': lambda bag, tmp: ['process_bag', str(bag), str(tmp / 'out')],
    'bag_player': lambda bag, tmp: ['bag_player', str(bag), '--rate', '100'],
    'rerun_view': lambda bag, tmp: ['rerun_view', '--bag', str(bag), '--save',
                                    str(tmp / 'view.rrd')],
}


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, 'CI': '1'}
    return subprocess.run(['ros2', 'run', 'needle_force_estimator', *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=180, env=env,
                          stdin=subprocess.DEVNULL, check=False)


def _typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _joint_state(store, i: int, names: list[str]):
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=0, nanosec=i * 1_000_000),
        frame_id='')
    return store.types['sensor_msgs/msg/JointState'](
        header=header, name=names, position=np.full(len(names), 1e-5 * i),
        velocity=np.array([], float), effort=np.array([], float))


def _wrench(store, i: int):
    types = store.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=i * 5_000_000),
        frame_id='ft_sensor')
    vec = types['geometry_msgs/msg/Vector3']
    return types['geometry_msgs/msg/WrenchStamped'](
        header=header, wrench=types['geometry_msgs/msg/Wrench'](
            force=vec(x=0.0, y=0.0, z=0.1), torque=vec(x=0.0, y=0.0, z=0.0)))


def make_bag(kind: str, path: Path) -> Path:
    """One bad bag (or non-bag) of the given kind at ``path``."""
    store = _typestore()
    if kind == 'missing':
        return path
    if kind == 'not_a_bag':
        path.mkdir()
        (path / 'notes.txt').write_text('not a bag\n')
        return path
    if kind == 'truncated':
        shutil.copytree(REFERENCE, path)
        mcap = next(path.glob('*.mcap'))
        data = mcap.read_bytes()
        mcap.write_bytes(data[:len(data) // 2])  # mid-chunk
        return path
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if kind == 'empty':
            writer.add_connection('/needle/joint_states', 'sensor_msgs/msg/JointState',
                                  typestore=store)
        elif kind == 'no_joint':
            joints = writer.add_connection('/needle/joint_states',
                                           'sensor_msgs/msg/JointState', typestore=store)
            wrench = writer.add_connection('/needle/wrench', 'geometry_msgs/msg/WrenchStamped',
                                           typestore=store)
            for i in range(1, 1000):
                writer.write(joints, i * 1_000_000, store.serialize_cdr(
                    _joint_state(store, i, ['rcm_yaw', 'carriage']), joints.msgtype))
                if i % 5 == 0:
                    writer.write(wrench, i * 1_000_000, store.serialize_cdr(
                        _wrench(store, i // 5), wrench.msgtype))
        elif kind == 'unknown_types':
            store.register(get_types_from_msg('float64 value\nstring note\n',
                                              'foo_msgs/msg/Bar'))
            bar = writer.add_connection('/foo/bar', 'foo_msgs/msg/Bar', typestore=store)
            for i in range(1, 100):
                writer.write(bar, i * 1_000_000, store.serialize_cdr(
                    store.types['foo_msgs/msg/Bar'](value=float(i), note='x'), bar.msgtype))
    return path


EXPECTED = {  # kind -> words the one line must contain
    'missing': 'no such bag',
    'not_a_bag': 'not a rosbag2 bag',
    'truncated': 'bag_recorder --repair',
    'empty': 'no messages',
    'no_joint': 'needle_insertion',
    'unknown_types': 'foo_msgs/msg/Bar',
}
#: What each tool can still do with a bag of each kind (the rest is exit 2).
USEFUL = {('bag_player', 'no_joint'), ('rerun_view', 'no_joint')}


@pytest.mark.parametrize('kind', list(EXPECTED))
@pytest.mark.parametrize('tool', list(TOOLS))
def test_bad_bag_gets_one_clear_line(tool: str, kind: str, tmp_path: Path) -> None:
    bag = make_bag(kind, tmp_path / kind)
    result = _run(TOOLS[tool](bag, tmp_path), tmp_path)
    output = result.stdout + result.stderr
    assert 'Traceback' not in output, output
    if (tool, kind) in USEFUL:  # plays / views what there is
        assert result.returncode == 0, output
        return
    assert result.returncode == 2, (result.returncode, output)
    errors = [line for line in result.stderr.splitlines() if line.strip()]
    assert any(EXPECTED[kind] in line for line in errors), output
    if tool == 'process_bag':
        assert not (tmp_path / 'out').exists(), 'nothing may be written for a bad input'
