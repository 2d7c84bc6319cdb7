"""The estimator's kernels compiled ahead of time (needle_force_estimator.aot) in the install.

tools/setup.sh builds the extension beside the installed modules. These tests run fresh
interpreters from / (the installed packages, as process_bag runs them, never the sources that
pytest's pythonpath puts first in this process):
- the AOT entry points give the JIT's and plain Python's results bit for bit on every call the
  offline path makes on a reference bag (aot_kernels_check.py), for every friction model;
- process_bag on the AOT kernels never imports numba, and a mismatched array is a TypeError;
- an extension whose sources were edited after the build is refused: the JIT runs instead.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'insert_25mm_s'
TISSUE = ROOT / 'src' / 'needle_force_estimator' / 'config' / 'gellan_a_needle_b.yaml'


def fresh(code: str, *args: str, env: dict[str, str] | None = None) -> str:
    """The last stdout line of ``python -c code args`` run from /."""
    result = subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                            timeout=120, cwd='/', stdin=subprocess.DEVNULL, env=env)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip().splitlines()[-1]


def test_aot_entry_points_equal_jit_and_python_bit_for_bit(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / 'tests' / 'aot_kernels_check.py'), str(BAG), str(tmp_path),
         str(TISSUE)], capture_output=True, text=True, timeout=120, cwd='/',
        stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert set(report) == {'friction_kernels._kernel', 'friction_kernels._kernel_displacement',
                           'friction_kernels._bank_displacement', 'cutting_kernel._bank_kernel',
                           'friction_kernels._sample_displacement', 'observer._observer_kernel',
                           'observer._lowpass_filtfilt', 'cutting_kernel._cutting_kernel'}
    for name, entry in report.items():
        assert entry['calls'] > 0, f'{name}: the offline path never called it'
        for pair in ('aot/jit', 'aot/python', 'jit/python'):
            differing, worst = entry[pair]
            assert differing == 0, f'{name} {pair}: {differing} of {entry["calls"]} calls ' \
                f'differ (largest relative difference {worst:.3g})'


_OFFLINE = """
import json, sys
import numpy as np
from needle_force_estimator.compiled import aot, jit
from needle_force_estimator.core import friction_kernels
from needle_force_estimator.cli import process_bag
code = process_bag.main([sys.argv[1], sys.argv[2], '--quiet'])
try:
    friction_kernels.KERNEL(np.arange(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(6),
                            np.zeros(14), np.empty((3, 5)), np.empty(3, np.int8))
    error = None
except TypeError as exc:
    error = str(exc)
print(json.dumps({'code': code, 'backend': jit.BACKEND, 'status': aot.status(),
                  'numba': sorted(m for m in sys.modules if m.split('.')[0] in
                                  ('numba', 'llvmlite')), 'error': error}))
"""


def test_process_bag_on_the_aot_kernels_never_imports_numba(tmp_path: Path) -> None:
    run = json.loads(fresh(_OFFLINE, str(BAG), str(tmp_path / 'out')))
    assert run['code'] == 0
    assert run['backend'] == 'aot', run['status']
    assert run['status'].startswith('loaded'), run['status']
    assert run['numba'] == [], f'imported {run["numba"][:5]}'
    assert (tmp_path / 'out' / 'metadata.yaml').is_file()
    # int64 stamps: the raw AOT function would read their bits as float64
    assert run['error'] is not None and "argument 'stamps'" in run['error'], run['error']
    assert 'float64' in run['error'] and 'int64' in run['error'], run['error']


_BACKEND = """
import json, sys
import needle_force_estimator
from needle_force_estimator.compiled import aot, jit
from needle_force_estimator.core import friction_kernels, observer
print(json.dumps({'file': needle_force_estimator.__file__, 'backend': jit.BACKEND,
                  'status': aot.status(), 'kernel': type(friction_kernels.KERNEL).__name__,
                  'filtfilt': type(observer._filtfilt).__name__,
                  'numba': 'numba' in sys.modules}))
"""


def test_a_stale_extension_is_refused(tmp_path: Path) -> None:
    installed = Path(fresh('import needle_force_estimator as p; print(p.__file__)')).parent
    assert 'install' in installed.parts, installed
    assert any(installed.glob('compiled/_aot_kernels*.so')), f'no extension in {installed}'
    copy = tmp_path / 'site' / 'needle_force_estimator'
    shutil.copytree(installed, copy, ignore=shutil.ignore_patterns('__pycache__'))
    env = {**os.environ, 'PYTHONPATH': f'{tmp_path / "site"}{os.pathsep}'
           f'{os.environ.get("PYTHONPATH", "")}', 'NUMBA_CACHE_DIR': str(tmp_path / 'cache')}
    same = json.loads(fresh(_BACKEND, env=env))
    assert Path(same['file']).parent == copy
    assert (same['backend'], same['numba']) == ('aot', False), same['status']
    with (copy / 'core' / 'friction_kernels.py').open('a') as source:
        source.write('\n# edited after the build\n')
    stale = json.loads(fresh(_BACKEND, env=env))
    assert stale['status'].startswith('stale'), stale['status']
    assert stale['backend'] == 'jit'
    assert (stale['kernel'], stale['filtfilt']) == ('CPUDispatcher', 'CPUDispatcher')
