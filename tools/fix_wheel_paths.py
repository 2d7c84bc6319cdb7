"""Repair the ROS 2 PyPI wheels' hard-coded build paths inside a virtual environment.

The wheels are built in a manylinux image where Python lives in /opt/python/cp311-cp311; their
CMake exports and ament index entries still name that prefix, so a rosidl build in the venv fails
with "Imported target ... includes non-existent path". This rewrites those paths to the running
interpreter's include directory, the venv's site-packages and the venv prefix. Only files under the
given venv are touched.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

BUILD_PREFIX = '/opt/python/cp311-cp311'


def main(venv: Path) -> int:
    """Rewrite every text file under ``venv/share`` that names the wheels' build prefix."""
    paths = sysconfig.get_paths()
    if not Path(paths['include'], 'Python.h').exists():
        print(f'fix_wheel_paths: no Python.h in {paths["include"]}: install python3-dev',
              file=sys.stderr)
        return 1
    site = Path(paths['purelib'])
    replacements = [
        (f'{BUILD_PREFIX}/include/python3.11', paths['include']),
        (f'{BUILD_PREFIX}/lib/python3.11/site-packages', str(site)),
        (BUILD_PREFIX, str(venv)),
    ]
    fixed = 0
    for path in (venv / 'share').rglob('*'):
        if not path.is_file() or path.suffix not in ('', '.cmake', '.txt', '.dsv', '.sh'):
            continue
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        if BUILD_PREFIX not in text:
            continue
        for old, new in replacements:
            text = text.replace(old, new)
        path.write_text(text)
        fixed += 1
    print(f'fix_wheel_paths: rewrote {fixed} files under {venv / "share"}')
    return 0


if __name__ == '__main__':
    sys.exit(main(Path(sys.argv[1]).resolve()))
