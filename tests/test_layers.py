"""The packages' layout: who may import whom, no import cycles, modules and folders of one job.

Read from the sources with ``ast`` (every import statement, at module level or inside a function,
counts), so a dependency cannot hide in a lazy import. Within ``needle_force_estimator`` each
folder is a layer with a rank (:data:`RANKS`, the diagram of docs/architecture.md): a module
imports its own rank and the ranks below, never above.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = ('needle_common', 'needle_robot_sim', 'needle_force_estimator')
#: package -> the suite's packages it must not import.
FORBIDDEN = {
    'needle_common': {'needle_robot_sim', 'needle_force_estimator'},
    'needle_robot_sim': {'needle_force_estimator'},
    'needle_force_estimator': {'needle_robot_sim'},
}
#: needle_force_estimator's folders (layers) -> rank; a module may import its rank and below.
#: ``''`` is the package's own ``__init__``. ``core`` and ``compiled`` share a rank: the cores'
#: kernels run through ``compiled.jit``, and ``compiled.aot_build`` compiles the cores' kernels.
RANKS = {
    '': 0, 'bag': 0,                          # rosbag2 I/O and its CDR layouts (no rclpy)
    'codec': 1,                               # the estimate messages as CDR bytes
    'core': 2, 'compiled': 2,                 # the pure cores and how their kernels run
    'control': 3,                             # the Insert action's pure core
    'ros': 4,                                 # the rclpy nodes
    'offline': 5, 'identify': 5, 'rerun': 5,  # the workflows over recordings, the views
    'cli': 6,                                 # the executables that are not nodes
}
MAX_LINES = 600
MAX_MODULES = 12
#: Modules left long for now (none: the simulator's step kernel and its array layouts were split
#: once the commanded mode landed).
LONG_FOR_NOW: set[str] = set()


def modules(package: str, src: Path = SRC) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of ``package`` (under ``src``)."""
    root = src / package / package
    found = {}
    for path in sorted(root.rglob('*.py')):
        parts = list(path.relative_to(root.parent).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts.pop()
        found['.'.join(parts)] = path
    return found


def imported(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules (absolute names, as far as they are known modules) that ``path`` imports."""
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            targets = [module] + [f'{module}.{alias.name}' for alias in node.names]
        for target in targets:
            while target and target not in known and '.' in target:
                target = target.rpartition('.')[0]
            out.add(target)
    out.discard(name)
    return out


@pytest.mark.parametrize('package', PACKAGES)
def test_no_package_imports_a_package_it_must_not(package: str) -> None:
    known = modules(package)
    wrong = sorted(f'{name} imports {target}' for name, path in known.items()
                   for target in imported(name, path, known)
                   if target.split('.')[0] in FORBIDDEN[package])
    assert not wrong, '\n'.join(wrong)


def layer(name: str) -> str:
    """The folder (layer) of a dotted module name of needle_force_estimator; '' for the top."""
    parts = name.split('.')
    return parts[1] if len(parts) > 1 else ''


def upward_imports(known: dict[str, Path]) -> list[str]:
    """``'<module> imports <module> (rank a < rank b)'`` for each import of a higher layer.

    A module in a folder without a rank is reported too (a new layer needs its place).
    """
    wrong = []
    for name, path in known.items():
        own = layer(name)
        if own not in RANKS:
            wrong.append(f'{name}: folder {own!r} has no rank in RANKS')
            continue
        targets = {t for t in imported(name, path, known)
                   if t.split('.')[0] == 'needle_force_estimator'}
        # ``from ..cli import tool`` names ``cli`` and ``cli.tool``: report the module
        for target in sorted(t for t in targets
                             if not any(o.startswith(t + '.') for o in targets)):
            other = layer(target)
            if RANKS.get(other, -1) > RANKS[own]:
                wrong.append(f'{name} imports {target} '
                             f'({own or "top"} {RANKS[own]} < {other} {RANKS[other]})')
    return sorted(wrong)


def test_the_estimator_imports_only_its_own_layer_and_below() -> None:
    wrong = upward_imports(modules('needle_force_estimator'))
    assert not wrong, '\n'.join(wrong)


def test_every_folder_of_the_estimator_has_a_rank() -> None:
    root = SRC / 'needle_force_estimator' / 'needle_force_estimator'
    folders = {p.parent.name for p in root.glob('*/__init__.py')}
    assert folders == set(RANKS) - {''}


def test_the_layer_check_catches_an_upward_import(tmp_path: Path) -> None:
    """A synthetic package: a node that imports the offline layer (as ros/pipeline_node did),
    a core module with a lazy import of a CLI, a folder without a rank; downward is fine."""
    root = tmp_path / 'needle_force_estimator' / 'needle_force_estimator'
    files = {
        '__init__.py': '',
        'core/__init__.py': '',
        'core/model.py': 'def late():\n    from ..cli import tool  # noqa\n',
        'ros/__init__.py': '',
        'ros/node.py': 'from ..offline.whole import STAGES\nfrom ..core import model\n',
        'offline/__init__.py': '',
        'offline/whole.py': 'from needle_force_estimator.core.model import late\n',
        'cli/__init__.py': '',
        'cli/tool.py': 'import needle_force_estimator.offline.whole\n',
        'attic/__init__.py': '',
    }
    for relative, text in files.items():
        (root / relative).parent.mkdir(parents=True, exist_ok=True)
        (root / relative).write_text(text)
    assert upward_imports(modules('needle_force_estimator', tmp_path)) == [
        'needle_force_estimator.attic: folder \'attic\' has no rank in RANKS',
        'needle_force_estimator.core.model imports needle_force_estimator.cli.tool '
        '(core 2 < cli 6)',
        'needle_force_estimator.ros.node imports needle_force_estimator.offline.whole '
        '(ros 4 < offline 5)',
    ]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


@pytest.mark.parametrize('package', PACKAGES)
def test_no_import_cycle_within_a_package(package: str) -> None:
    known = modules(package)
    graph = {name: {t for t in imported(name, path, known) if t in known}
             for name, path in known.items()}
    assert not cycles(graph)


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]


@pytest.mark.parametrize('package', PACKAGES)
def test_modules_and_folders_stay_small(package: str) -> None:
    known = modules(package)
    long = sorted(f'{path.relative_to(SRC)}: {n} lines' for path in known.values()
                  if (n := len(path.read_text().splitlines())) > MAX_LINES
                  and str(path.relative_to(SRC)) not in LONG_FOR_NOW)
    assert not long, '\n'.join(long)
    folders: dict[Path, int] = {}
    for path in known.values():
        if path.name != '__init__.py':
            folders[path.parent] = folders.get(path.parent, 0) + 1
    crowded = sorted(f'{folder.relative_to(SRC)}: {n} modules'
                     for folder, n in folders.items() if n > MAX_MODULES)
    assert not crowded, '\n'.join(crowded)
