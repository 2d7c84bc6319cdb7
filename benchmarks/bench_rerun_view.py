"""Offline Rerun logging speed as a multiple of real time: a synthetic run and reference bags.

Run: python benchmarks/bench_rerun_view.py [SECONDS] [BAG ...]
     (default 60 s of synthetic data and bags/insert_12mm_s)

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

import rerun as rr  # noqa: E402

from needle_force_estimator import bagio, rerun_views  # noqa: E402
from needle_force_estimator.tools import rerun_view as tool  # noqa: E402

rerun_views.disable_analytics()  # CI=1 (unless NEEDLE_RERUN_ANALYTICS=1) for any child
REFERENCE_BAGS = [ROOT / 'bags' / 'insert_12mm_s']


def bag_speed(bag: Path, out: Path, repeats: int = 3) -> tuple[float, float, int]:
    """Best wall time [s] of ``rerun_view --bag`` on ``bag``, its span [s], messages read."""
    best = float('inf')
    span, n = 0.0, 0
    for _ in range(repeats):
        with bagio.BagReader(bag) as reader:
            present, _ = tool.check_bag_topics(reader.topics, '/needle', err=io.StringIO())
            rec = rr.RecordingStream(tool.APPLICATION_ID)
            rec.save(out, default_blueprint=rerun_views.build_blueprint())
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
    bagio.typestore()
    run = rerun_views.synthetic_run(seconds)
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
        rec.save(out, default_blueprint=rerun_views.build_blueprint())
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
        tool.write_run_bag(bag, run)
        print(f'(bag written in {time.perf_counter() - t1:.1f} s, not timed)')
        out = Path(tmp) / 'bag.rrd'
        with bagio.BagReader(bag) as reader:
            present, _ = tool.check_bag_topics(reader.topics, '/needle')
            rec = rr.RecordingStream(tool.APPLICATION_ID)
            rec.save(out, default_blueprint=rerun_views.build_blueprint())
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


if __name__ == '__main__':
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0,
         [Path(b) for b in sys.argv[2:]] or None)
