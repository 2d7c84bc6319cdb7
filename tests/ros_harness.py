"""Launch-free integration-test harness: isolated contexts, `ros2 run` subprocesses, waiting.

Import it from tests (``tests/`` is on ``sys.path`` under pytest's rootdir import mode)::

    from ros_harness import RosProcess, wait_for_messages

The environment isolation (``ROS_DOMAIN_ID`` unique per test run and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) is applied by ``conftest.py`` before any test runs,
so every node of the run, in-process or child process, shares one private domain.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parents[1]
#: Where a `RosProcess` given no ``log_dir`` writes its log: ``conftest.py`` points it at a
#: directory of pytest's own temporary tree for the session, so a test run leaves no file in
#: the system's temporary directory. None (a script using the harness): a file there, removed
#: by `RosProcess.stop` once its text is read back.
LOG_DIR: Path | None = None


def isolate_environment(environ: dict[str, str] | None = None) -> int:
    """Set a run-unique ROS_DOMAIN_ID and localhost-only discovery; return the domain id.

    The domain id comes from the process id so parallel test runs on one machine (a developer's
    run beside CI, or beside other ROS processes) do not see each other. Ids 1..100 are used:
    they stay clear of the default domain 0 and inside Fast DDS's port range.
    """
    env = os.environ if environ is None else environ
    if 'NEEDLE_TEST_DOMAIN_ID' not in env:
        env['NEEDLE_TEST_DOMAIN_ID'] = str(1 + (os.getpid() * 7919 + int(time.time())) % 100)
    env['ROS_DOMAIN_ID'] = env['NEEDLE_TEST_DOMAIN_ID']
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if env.get('NEEDLE_RERUN_ANALYTICS') != '1':  # Rerun 0.41 sends no analytics under CI
        env.setdefault('CI', '1')
        env.pop('FORCE_RERUN_ANALYTICS', None)
    env['PYTHONUNBUFFERED'] = '1'
    return int(env['ROS_DOMAIN_ID'])


class RosContext:
    """An isolated rclpy ``Context`` with its own executor; use as a context manager."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        # the events executor keeps up with kHz topics in the test process (DEVELOPERS.md)
        self.executor = EventsExecutor(context=self.context)
        self._nodes: list[Node] = []

    def node(self, name: str, **kwargs: Any) -> Node:
        """Create a node in this context and add it to the executor."""
        node = Node(name, context=self.context, **kwargs)
        self.add(node)
        return node

    def add(self, node: Node) -> Node:
        """Add an existing node (built with ``context=self.context``) to the executor."""
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_for(self, seconds: float) -> None:
        """Spin the executor for a wall-clock duration."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` seconds pass; return the predicate."""
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        """Destroy the nodes, the executor and the context."""
        for node in self._nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self._nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> RosContext:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def reliable_qos(depth: int = 1000) -> QoSProfile:
    """A reliable QoS deep enough to keep every sample of a short test run."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def wait_for_messages(ros: RosContext, topic: str, msg_type: type, count: int, timeout: float,
                      *, qos: QoSProfile | int | None = None,
                      node: Node | None = None,
                      until: Callable[[list[Any]], bool] | None = None) -> list[Any]:
    """Subscribe to ``topic`` and spin until ``count`` messages (or ``until(msgs)``) or timeout.

    Returns the messages received (possibly fewer than ``count`` on timeout; assert on it).
    """
    received: list[Any] = []
    owner = node if node is not None else ros.node(f'wait_{abs(hash((topic, time.time())))}')
    sub = owner.create_subscription(msg_type, topic, received.append,
                                    qos if qos is not None else reliable_qos())
    done = until if until is not None else (lambda msgs: len(msgs) >= count)
    ros.spin_until(lambda: done(received), timeout)
    owner.destroy_subscription(sub)
    return received


class RosProcess:
    """An executable started through ``ros2 run`` in its own process group, stopped cleanly.

    Output goes to a log file (``self.log_path``) so a full pipe never blocks the child;
    ``output()`` reads it back for assertions and failure messages. The file is in ``log_dir``,
    else in :data:`LOG_DIR`, else in the system's temporary directory, where `stop` removes it
    (``output()`` then returns the text it read before).
    """

    def __init__(self, package: str, executable: str, args: Sequence[str] = (),
                 *, ros_args: Sequence[str] = (), env: dict[str, str] | None = None,
                 cwd: str | Path | None = None, prefix: str | None = None,
                 log_dir: str | Path | None = None) -> None:
        ros2 = shutil.which('ros2')
        if ros2 is None:
            raise RuntimeError('no ros2 command on PATH: run `source env.sh` first')
        cmd = [ros2, 'run']
        if prefix is not None:
            cmd += ['--prefix', prefix]
        cmd += [package, executable, *args]
        if ros_args:
            cmd += ['--ros-args', *ros_args]
        self.cmd = cmd
        directory = log_dir if log_dir is not None else LOG_DIR
        fd, name = tempfile.mkstemp(prefix=f'{executable}-', suffix='.log',
                                    dir=None if directory is None else str(directory))
        self.log_path = Path(name)
        self._log = os.fdopen(fd, 'w')
        self._remove_log = directory is None  # a file of the system's temporary directory
        self._final_output: str | None = None
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=env, cwd=cwd,
                                     start_new_session=True)

    @property
    def returncode(self) -> int | None:
        """The exit code, or None while running."""
        return self.proc.poll()

    def output(self) -> str:
        """Everything the process printed so far."""
        if self._final_output is not None:
            return self._final_output
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit by itself; raise TimeoutError with its output if not."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise TimeoutError(f'{self.cmd} still running after {timeout} s:\n'
                               f'{self.output()[-3000:]}') from None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT the process group (as Ctrl-C would), escalate to SIGTERM then SIGKILL."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        code = self.proc.wait()
        if self._remove_log and self._final_output is None:
            self._final_output = self.log_path.read_text(errors='replace')
            self.log_path.unlink(missing_ok=True)
        return code

    def __enter__(self) -> RosProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
