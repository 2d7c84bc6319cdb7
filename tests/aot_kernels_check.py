"""Run in a fresh interpreter from /: the AOT kernels against numba's JIT and plain Python.

``python aot_kernels_check.py BAG OUT_DIR PARAMS_FILE`` runs ``process_bag`` on BAG in four
set-ups (the default zero-lag stream; ``--causal``; PARAMS_FILE, the displacement drive with a
tissue; PARAMS_FILE in the 'detected' contact mode with the causal velocity, the per-sample
pipeline), recording the calls the offline path makes to a compiled entry point
(:data:`needle_force_estimator.aot.ENTRY_POINTS`) with copies of their arguments (the first
:data:`KEEP` per entry point and set-up), and adds friction
kernel calls with the model switched to each of the five. It then replays each recorded call
through the AOT function, the numba JIT version of the same function (:func:`jit.numba_family`,
loaded from the install's cache) and the plain Python function, and prints one JSON line: per
entry point the number of calls and, per pair of runtimes, the number of calls whose results
(return value and every array argument after the call) differ in any bit, and the largest
relative difference.
"""

from __future__ import annotations

import copy
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from needle_force_estimator.cli import process_bag
from needle_force_estimator.compiled import aot, jit
from needle_force_estimator.core import (
    cutting_kernel,
    friction,
    friction_kernels,
    observer,
    tissue_bank,
)

MODULES = {'friction_kernels': friction_kernels, 'observer': observer,
           'cutting_kernel': cutting_kernel}
# where the offline path looks each entry point up: (module object, attribute)
CALL_SITES = {
    ('friction_kernels', '_kernel'): (friction, '_COMPILED_KERNEL'),
    ('friction_kernels', '_kernel_displacement'): (friction, '_COMPILED_DISPLACEMENT'),
    ('friction_kernels', '_bank_displacement'): (tissue_bank, 'BANK_DISPLACEMENT'),
    ('friction_kernels', '_sample_displacement'): (friction, 'SAMPLE_DISPLACEMENT'),
    ('observer', '_observer_kernel'): (observer, '_compiled_kernel'),
    ('observer', '_lowpass_filtfilt'): (observer, '_filtfilt'),
    ('cutting_kernel', '_cutting_kernel'): (cutting_kernel, 'KERNEL'),
    ('cutting_kernel', '_bank_kernel'): (tissue_bank, 'BANK_KERNEL'),
}
RECORDED: dict[tuple[str, str], list[tuple[Any, ...]]] = {key: [] for key in CALL_SITES}
#: calls recorded per entry point and set-up: the default one's tissue search runs the friction
#: kernel for 61 candidates, which the first ones represent (the rigid tissue's, tissue states)
KEEP = 12
SETUP = [0]
KEPT: dict[tuple[tuple[str, str], int], int] = {}


def recorder(key: tuple[str, str], function: Callable[..., Any]) -> Callable[..., Any]:
    def call(*args: Any) -> Any:
        kept = KEPT.get((key, SETUP[0]), 0)
        if kept < KEEP:
            KEPT[key, SETUP[0]] = kept + 1
            RECORDED[key].append(copy.deepcopy(args))
        return function(*args)
    return call


def outcome(function: Callable[..., Any], args: tuple[Any, ...]) -> list[Any]:
    """The return value and the array arguments after the call (on copies of ``args``)."""
    work = copy.deepcopy(args)
    result = function(*work)
    items = list(result) if isinstance(result, tuple) else [result]
    return items + [a for a in work if isinstance(a, np.ndarray)]


def compare(a: list[Any], b: list[Any]) -> tuple[bool, float]:
    """(bit for bit equal, largest relative difference of the finite values)."""
    same, worst = True, 0.0
    for x, y in zip(a, b, strict=True):
        x_arr, y_arr = np.asarray(x), np.asarray(y)
        x_arr = x_arr.astype(np.float64) if x_arr.dtype.kind in 'biuf' else x_arr
        y_arr = y_arr.astype(np.float64) if y_arr.dtype.kind in 'biuf' else y_arr
        if x_arr.shape != y_arr.shape or x_arr.tobytes() != y_arr.tobytes():
            same = False
            if x_arr.shape == y_arr.shape:
                ok = np.isfinite(x_arr) & np.isfinite(y_arr)
                if not np.array_equal(np.isnan(x_arr), np.isnan(y_arr)):
                    worst = float('inf')
                scale = np.maximum(np.abs(x_arr[ok]), np.abs(y_arr[ok]))
                diff = np.abs(x_arr[ok] - y_arr[ok])
                rel = diff / np.where(scale > 0.0, scale, 1.0)
                worst = max(worst, float(rel.max(initial=0.0)))
            else:
                worst = float('inf')
    return same, worst


def main() -> None:
    bag, out, params = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    assert jit.BACKEND == 'aot', (jit.BACKEND, aot.status())
    aot_functions = {key: getattr(*site) for key, site in CALL_SITES.items()}
    for key, (module, attribute) in CALL_SITES.items():
        setattr(module, attribute, recorder(key, aot_functions[key]))
    detected = out / 'detected.yaml'
    detected.write_text('/**/friction_estimator:\n  ros__parameters:\n'
                        '    contact_mode: detected\n')
    for k, extra in enumerate(([], ['--causal'], ['--params-file', params],
                               ['--params-file', params, '--params-file', str(detected),
                                '--causal'])):
        SETUP[0] = k
        assert process_bag.main([bag, str(out / f'run{k}'), '--quiet', *extra]) == 0, extra
    assert 'numba' not in sys.modules, 'the AOT runs imported numba'
    assert not compare([np.ones(3)], [np.array([1.0, 1.0, np.nextafter(1.0, 2.0)])])[0]
    for name in ('_kernel', '_kernel_displacement'):  # every friction model on the same input
        recorded = RECORDED['friction_kernels', name]
        for model in range(friction_kernels.MODEL_KARNOPP + 1):
            for args in recorded[:3]:
                params = args[5].copy()
                params[0] = float(model)
                recorded.append((*args[:5], params, *args[6:]))
    report: dict[str, Any] = {}
    for (module, name), calls in RECORDED.items():
        namespace = vars(MODULES[module])
        jitted = jit.numba_family(namespace, jit.FAMILIES[namespace['__name__']])[name]
        runtimes = {'aot': aot_functions[module, name], 'jit': jitted, 'python': namespace[name]}
        entry: dict[str, Any] = {'calls': len(calls)}
        for first, second in (('aot', 'jit'), ('aot', 'python'), ('jit', 'python')):
            entry[f'{first}/{second}'] = [0, 0.0]
        for args in calls:
            results = {label: outcome(function, args) for label, function in runtimes.items()}
            for first, second in (('aot', 'jit'), ('aot', 'python'), ('jit', 'python')):
                same, worst = compare(results[first], results[second])
                tally = entry[f'{first}/{second}']
                tally[0] += 0 if same else 1
                tally[1] = max(tally[1], worst)
        report[f'{module}.{name}'] = entry
    print(json.dumps(report))


if __name__ == '__main__':
    main()
