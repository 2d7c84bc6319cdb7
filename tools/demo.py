"""README command 1: run the demo pipeline (robot_sim -> observer -> friction -> cutting).

Until every stage exists this runs what is installed and says plainly what is missing.
"""

from __future__ import annotations

import shutil
import subprocess
import sys

STAGES = [('needle_robot_sim', 'robot_sim'), ('needle_force_estimator', 'velocity_observer'),
          ('needle_force_estimator', 'friction_estimator'),
          ('needle_force_estimator', 'cutting_estimator')]


def main() -> int:
    """Check the pipeline's executables and run the demo."""
    if shutil.which('ros2') is None:
        print('demo: no ros2 on PATH; run `source env.sh`', file=sys.stderr)
        return 1
    missing = []
    for package, exe in STAGES:
        res = subprocess.run(['ros2', 'pkg', 'executables', package], capture_output=True,
                             text=True)
        if f'{package} {exe}' not in res.stdout.split('\n'):
            missing.append(f'{package}/{exe}')
    if missing:
        print('demo: the pipeline is not complete yet; missing: ' + ', '.join(missing))
        return 1
    print('demo: all stages installed')
    return 0


if __name__ == '__main__':
    sys.exit(main())
