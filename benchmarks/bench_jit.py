"""JIT start-up: how long a fresh process takes to its first estimate, cache warm and cold.

Every figure comes from a process started fresh (``python -c``), as a user's run is:

* start to first estimate: interpreter start, imports, kernel load (or compile), and the offline
  core over 100 joint samples (0.1 s at 1 kHz); timed from before the process is
  started to the line it prints after the estimate;
* process_bag split: the kernels' load (warm: the cache files beside the installed modules) or
  compile (cold: an empty ``NUMBA_CACHE_DIR``, as before the JIT compiled once per machine),
  then ``process_bag`` itself (its own summary line: read, estimate, write).

    python benchmarks/bench_jit.py [BAG]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / 'src' / 'needle_force_estimator' / 'config' / 'paper_case1.yaml'

FIRST_ESTIMATE = '''
import numpy as np
from needle_force_estimator.offline import whole_bag as offline
configs = offline.load_configs({params!r})
t = np.arange(100) * 1e-3
est = offline.estimate(configs, t, 1e-3 * t, t[::5], np.zeros(20))
assert est.cutting.valid.any()
print('first-estimate', flush=True)
'''

SPLIT = '''
import time
t0 = time.perf_counter()
from needle_force_estimator.core import friction_kernels, observer
from needle_force_estimator.cli import process_bag
t1 = time.perf_counter()
friction_kernels.warm_up()
observer.warm_up()
t2 = time.perf_counter()
code = process_bag.main([{bag!r}, {out!r}, '--params-file', {params!r}, '--quiet'])
t3 = time.perf_counter()
print(f'split import {{t1 - t0:.2f}} s, kernels {{t2 - t1:.2f}} s, process_bag {{t3 - t2:.2f}} s '
      f'(exit {{code}})', flush=True)
'''


def fresh(code: str, env: dict[str, str]) -> tuple[float, str]:
    """Run code in a fresh interpreter; (wall time to its exit [s], its output)."""
    start = time.perf_counter()
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            env=env, check=False, cwd='/')
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f'bench_jit: child failed:\n{result.stderr}')
    return elapsed, (result.stdout + result.stderr).strip()


def main() -> None:
    bag = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / 'bags' / 'identification_case1'
    warm_env = dict(os.environ)
    warm_env.pop('NUMBA_CACHE_DIR', None)
    with tempfile.TemporaryDirectory() as tmp:
        cold_env = {**warm_env, 'NUMBA_CACHE_DIR': str(Path(tmp) / 'numba-cold')}
        fresh(FIRST_ESTIMATE.format(params=str(PARAMS)), warm_env)  # warm the cache
        for label, env in (('warm cache', warm_env), ('cold cache', cold_env)):
            for attempt in range(2):
                if label == 'cold cache':  # empty again: every cold run compiles
                    subprocess.run(['rm', '-rf', env['NUMBA_CACHE_DIR']], check=True)
                elapsed, _ = fresh(FIRST_ESTIMATE.format(params=str(PARAMS)), env)
                print(f'{label}: start to first estimate {elapsed:.2f} s (run {attempt + 1})')
        for label, env in (('warm cache', warm_env), ('cold cache', cold_env)):
            if label == 'cold cache':
                subprocess.run(['rm', '-rf', env['NUMBA_CACHE_DIR']], check=True)
            out = str(Path(tmp) / f'out-{label.split()[0]}')
            elapsed, text = fresh(SPLIT.format(bag=str(bag), out=out, params=str(PARAMS)), env)
            lines = [line for line in text.splitlines()
                     if line.startswith(('split', 'process_bag'))]
            print(f'{label}: process_bag {bag.name} in a fresh process, {elapsed:.2f} s wall')
            for line in lines:
                print(f'    {line}')


if __name__ == '__main__':
    main()
