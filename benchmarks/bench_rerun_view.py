"""Offline Rerun logging speed as a multiple of real time: a synthetic run and reference bags.

Run: python benchmarks/bench_rerun_view.py [SECONDS] [BAG ...]
     (default 60 s of synthetic data and bags/insert_12mm_s)

Also prints the live path's capacity (`rerun_live.LiveSource`: a burst of 1 kHz joint states and
200 Hz wrench samples sent on a local DDS domain, then drained and decoded + logged, each timed) as
messages per second against the ~3.6k messages/s of a 1 kHz run with estimates and truth.

Prints the core logging columns straight from arrays (``NeedleRerunLogger`` batches to an .rrd
file), the whole ``rerun_view --bag`` path (MCAP chunks read through their message indexes,
columnar CDR decoding, logging, file written) on a bag of the synthetic run, and the same path
on each reference bag (best of three runs; the machine may be shared). Start-up (imports,
numba loading its compiled forward kinematics, the typestore) is excluded and printed
separately.
"""

from __future__ import annotations

import io
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _pkg in ('needle_force_estimator', 'needle_robot_sim'):
    sys.path.insert(0, str(ROOT / 'src' / _pkg))
sys.path.insert(0, str(ROOT / 'src' / 'needle_force_estimator' / 'test'))  # rerun_fixtures

import rerun as rr  # noqa: E402
from rerun_fixtures import synthetic_run, write_run_bag  # noqa: E402

from needle_force_estimator.bag import BagReader, typestore  # noqa: E402
from needle_force_estimator.cli import rerun_view as tool  # noqa: E402
from needle_force_estimator.rerun import analytics  # noqa: E402
from needle_force_estimator.rerun import blueprint as rerun_blueprint  # noqa: E402
from needle_force_estimator.rerun import views as rerun_views  # noqa: E402

analytics.disable_analytics()  # CI=1 (unless NEEDLE_RERUN_ANALYTICS=1) for any child
REFERENCE_BAGS = [ROOT / 'bags' / 'insert_12mm_s']


def bag_speed(bag: Path, out: Path, repeats: int = 3) -> tuple[float, float, int]:
    """Best wall time [s] of ``rerun_view --bag`` on ``bag``, its span [s], messages read."""
    best = float('inf')
    span, n = 0.0, 0
    for _ in range(repeats):
        with BagReader(bag) as reader:
            present, _ = tool.check_bag_topics(reader.topics, '/needle', err=io.StringIO())
            rec = rr.RecordingStream(tool.APPLICATION_ID)
            rec.save(out, default_blueprint=rerun_blueprint.build_blueprint())
            logger = rerun_views.NeedleRerunLogger(rec)
            logger.warm_up()
            start = time.perf_counter()
            counts = tool.log_bag(logger, reader, present)
            rec.flush()
            best = min(best, time.perf_counter() - start)
            rec.disconnect()
            span, n = reader.duration * 1e-9, sum(counts.values())
    return best, span, n


def main(seconds: float = 60.0, bags: list[Path] | None = None) -> None:
    """Print the logging speeds for ``seconds`` of synthetic data and the reference bags."""
    t0 = time.perf_counter()
    typestore()
    run = synthetic_run(seconds)
    warm = rerun_views.NeedleRerunLogger(rr.RecordingStream('warm-up'))
    warm.warm_up()
    startup = time.perf_counter() - t0
    n_msgs = sum(len(d['stamps']) for d in run.values())
    print(f'synthetic run: {seconds:.0f} s, {n_msgs} messages '
          '(1 kHz joint states/velocity/friction, 200 Hz wrench/cutting/truth)')
    print(f'start-up (imports, numba, data): {startup:.2f} s')
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'core.rrd'
        rec = rr.RecordingStream(tool.APPLICATION_ID)
        rec.save(out, default_blueprint=rerun_blueprint.build_blueprint())
        logger = rerun_views.NeedleRerunLogger(rec)
        logger.warm_up()
        start = time.perf_counter()
        rerun_views.log_run(logger, run)
        rec.flush()
        core = time.perf_counter() - start
        rec.disconnect()
        print(f'core (arrays -> .rrd): {core:.3f} s = {seconds / core:.0f}x real time, '
              f'{out.stat().st_size / 1e6:.1f} MB')

        bag = Path(tmp) / 'bag'
        t1 = time.perf_counter()
        write_run_bag(bag, run)
        print(f'(bag written in {time.perf_counter() - t1:.1f} s, not timed)')
        out = Path(tmp) / 'bag.rrd'
        with BagReader(bag) as reader:
            present, _ = tool.check_bag_topics(reader.topics, '/needle')
            rec = rr.RecordingStream(tool.APPLICATION_ID)
            rec.save(out, default_blueprint=rerun_blueprint.build_blueprint())
            logger = rerun_views.NeedleRerunLogger(rec)
            logger.warm_up()
            start = time.perf_counter()
            tool.log_bag(logger, reader, present)
            rec.flush()
            full = time.perf_counter() - start
            rec.disconnect()
        print(f'rerun_view --bag (read + decode + log): {full:.3f} s = '
              f'{seconds / full:.0f}x real time (target >= 50x)')
        for bag in REFERENCE_BAGS if bags is None else bags:
            best, span, n = bag_speed(bag, Path(tmp) / 'ref.rrd')
            print(f'rerun_view --bag {bag.name} ({span:.1f} s, {n} messages): {best:.3f} s = '
                  f'{span / best:.0f}x real time (target >= 50x)')


def live_capacity(n_joint: int = 5000) -> None:
    """Print how fast `LiveSource` drains, and decodes + logs, a burst of messages."""
    import os

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from needle_force_estimator.rerun.live import LiveSource

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=150 + os.getpid() % 50)
    try:
        rec = rr.RecordingStream(tool.APPLICATION_ID)
        with tempfile.TemporaryDirectory() as tmp:
            rec.save(Path(tmp) / 'live.rrd', default_blueprint=rerun_blueprint.build_blueprint())
            logger = rerun_views.NeedleRerunLogger(rec)
            logger.warm_up()
            source = LiveSource(logger, namespace='/bench', context=ctx)
            talker = rclpy.create_node('bench_talker', namespace='/bench', context=ctx)
            qos = QoSProfile(depth=n_joint, reliability=ReliabilityPolicy.RELIABLE)
            js_pub = talker.create_publisher(JointState, 'joint_states', qos)
            wr_pub = talker.create_publisher(WrenchStamped, 'wrench', qos)
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and (js_pub.get_subscription_count() == 0
                                                   or wr_pub.get_subscription_count() == 0):
                time.sleep(0.01)
            names = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation',
                     'stylet_insertion']
            for k in range(n_joint):
                js = JointState(name=names, position=[0.0, 0.1, 1e-5 * k, 0.0, 0.0])
                js.header.stamp.sec, js.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
                js_pub.publish(js)
                if k % 5 == 0:
                    wr = WrenchStamped()
                    wr.header.stamp = js.header.stamp
                    wr.wrench.force.z = 1e-3 * k
                    wr_pub.publish(wr)
            expected = n_joint + (n_joint + 4) // 5
            drain = 0.0
            taken = 0
            while time.monotonic() < deadline and taken < expected:
                start = time.perf_counter()
                got = source.drain()
                drain += time.perf_counter() - start
                taken += got
                if not got:
                    time.sleep(0.005)
            start = time.perf_counter()
            source.flush()
            rec.flush()
            log = time.perf_counter() - start
            source.destroy()
            talker.destroy_node()
            rec.disconnect()
    finally:
        rclpy.try_shutdown(context=ctx)
    per_msg = (drain + log) / max(taken, 1)
    print(f'live: {taken} of {expected} messages; drain {taken / max(drain, 1e-9):.0f} msg/s, '
          f'decode + log {taken / max(log, 1e-9):.0f} msg/s, together {1 / per_msg:.0f} msg/s '
          f'= {1 / per_msg / 3600:.1f}x the ~3.6k msg/s of a 1 kHz run')


if __name__ == '__main__':
    live_capacity()
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0,
         [Path(b) for b in sys.argv[2:]] or None)
