"""Run a command while another process keeps one core busy: ``python tools/under_load.py CMD...``.

``make test-under-load`` runs the test suite this way: CI machines and laptops are often busy,
and a test that only passes on an idle machine fails there some day. The load is a separate
process spinning in a loop (one core of the two here), started before the command and stopped
after it; the command's exit code is returned.
"""

from __future__ import annotations

import subprocess
import sys
import time


def main(argv: list[str]) -> int:
    """Start the busy process, run ``argv``, stop the busy process; return ``argv``'s code."""
    if not argv:
        print('usage: under_load.py COMMAND [ARG ...]', file=sys.stderr)
        return 2
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    started = time.monotonic()
    try:
        code = subprocess.call(argv)
    finally:
        busy.kill()
        busy.wait()
    print(f'[under_load] one core kept busy for {time.monotonic() - started:.0f} s; '
          f'{" ".join(argv)} exited {code}', file=sys.stderr)
    return code


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
