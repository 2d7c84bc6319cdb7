"""Write requirements.txt from the packages pip installed in the running environment.

Usage: ``.venv/bin/python tools/lock.py > requirements.txt`` after ``pip install`` of a new
dependency. Distributions without an INSTALLER record (the egg-info trees the ROS wheels carry
inside them) are not on any registry and are left out.
"""

from __future__ import annotations

import importlib.metadata as md

SKIP = {'pip'}


def main() -> None:
    """Print the pinned requirement lines, sorted by name."""
    rows = {}
    for dist in md.distributions():
        if dist.read_text('INSTALLER') is None:
            continue
        name = dist.metadata['Name']
        if name.lower() not in SKIP:
            rows[name.lower()] = f'{name}=={dist.version}'
    print('# Fully pinned Python environment of the suite (ROS 2 Jazzy from PyPI wheels + tools).')
    print('# Installed by tools/setup.sh into .venv; regenerate with tools/lock.py (see there).')
    for key in sorted(rows):
        print(rows[key])


if __name__ == '__main__':
    main()
