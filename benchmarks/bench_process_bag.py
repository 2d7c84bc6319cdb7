"""Offline processing speed: process_bag over a reference bag, as a multiple of real time.

Runs the tool's own code path (read, estimate, write) in this process, for the batch kernels
(contact mode 'fixed'/'tracked') and the per-sample pipeline (contact mode 'detected').

    python benchmarks/bench_process_bag.py [BAG]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from needle_force_estimator import offline
    from needle_force_estimator.tools import process_bag
    bags = [Path(sys.argv[1])] if len(sys.argv) > 1 else [ROOT / 'bags' / 'insert_12mm_s',
                                                         ROOT / 'bags' / 'identification_case1']
    config = ROOT / 'src' / 'needle_force_estimator' / 'config'
    params = {'insert_12mm_s': config / 'porcine_tissue.yaml',
              'identification_case1': config / 'friction_case1.yaml'}
    offline.estimate  # noqa: B018 - import (and JIT cache load) before timing
    for bag in bags:
        with tempfile.TemporaryDirectory() as tmp:
            args = [str(bag), str(Path(tmp) / 'out'), '--quiet']
            if bag.name in params:
                args += ['--params-file', str(params[bag.name])]
            process_bag.main(args)  # warm-up: numba caches, imports
            start = time.perf_counter()
            code = process_bag.main([*args[:1], str(Path(tmp) / 'out2'), *args[2:]])
            elapsed = time.perf_counter() - start
        print(f'{bag.name}: exit {code}, {elapsed:.2f} s wall (see the line above for the '
              'tool\'s own x real time figure)')


if __name__ == '__main__':
    main()
