"""The JIT compiles once per machine: a second process_bag run adds or rewrites no cache file.

The friction, observer and cutting batch kernels run from the AOT extension when it is built
(test_aot_kernels.py); without it (or with it stale) they are module-level ``njit(cache=True)``
functions, and a process that finds their cache files beside the installed modules loads them
and compiles nothing. The test runs ``process_bag`` on that JIT fallback
(``NEEDLE_FORCE_ESTIMATOR_NO_AOT=1``) twice, each in a fresh process, on a reference bag and
compares the numba cache directories of the installed estimator modules before and after the
second run.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'identification_case1'
PARAMS = ROOT / 'src' / 'needle_force_estimator' / 'config' / 'paper_case1.yaml'
JIT_ENV = {**os.environ, 'NEEDLE_FORCE_ESTIMATOR_NO_AOT': '1'}


# Run from / in a fresh interpreter: the installed modules (those process_bag runs), never the
# sources that pytest's pythonpath puts first in this process.
_LOCATE = """
from pathlib import Path
from needle_force_estimator.core import cutting_kernel, friction_kernels, observer
from needle_force_estimator.compiled import jit
assert jit.BACKEND == 'jit', jit.BACKEND
for module, kernel in ((friction_kernels, friction_kernels.KERNEL),
                       (observer, observer._compiled_kernel),
                       (cutting_kernel, cutting_kernel.KERNEL)):
    path = getattr(getattr(kernel, '_cache', None), '_cache_path', None)
    print(path or Path(module.__file__).parent / '__pycache__')
"""


def cache_directories() -> set[Path]:
    """Where numba keeps the compiled kernels of the installed modules (as numba locates it)."""
    result = subprocess.run([sys.executable, '-c', _LOCATE], capture_output=True, text=True,
                            timeout=120, cwd='/', stdin=subprocess.DEVNULL, check=True,
                            env=JIT_ENV)
    dirs = {Path(line) for line in result.stdout.split()}
    assert all('install' in d.parts for d in dirs), f'not the installed modules: {dirs}'
    return dirs


def snapshot(dirs: set[Path]) -> dict[str, int]:
    """Cache file -> modification time [ns] (numba index and code files)."""
    return {str(p): p.stat().st_mtime_ns for d in dirs if d.is_dir()
            for p in d.iterdir() if p.suffix in ('.nbi', '.nbc')}


def run_process_bag(out: Path) -> None:
    result = subprocess.run(
        [shutil.which('ros2') or 'ros2', 'run', 'needle_force_estimator', 'process_bag',
         str(BAG), str(out), '--params-file', str(PARAMS), '--quiet'],
        capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL, env=JIT_ENV)
    assert result.returncode == 0, result.stderr


def test_second_process_compiles_nothing(tmp_path: Path) -> None:
    dirs = cache_directories()
    run_process_bag(tmp_path / 'first')  # compiles only if the install was not warmed up
    before = snapshot(dirs)
    assert any(name.endswith('.nbc') for name in before), f'no numba cache file in {dirs}'
    for kernel in ('friction_kernels._kernel-', 'observer._observer_kernel-',
                   'observer._lowpass_filtfilt-', 'cutting_kernel._cutting_kernel-'):
        assert any(kernel in name and name.endswith('.nbc') for name in before), kernel
    run_process_bag(tmp_path / 'second')
    after = snapshot(dirs)
    added = sorted(set(after) - set(before))
    rewritten = sorted(name for name in before if after.get(name) != before[name])
    assert not added, f'the second run added cache files: {added}'
    assert not rewritten, f'the second run rewrote cache files: {rewritten}'
