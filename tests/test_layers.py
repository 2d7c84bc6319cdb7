"""The packages' layout: who may import whom, no import cycles, modules and folders of one job.

Read from the sources with ``ast`` (every import statement, at module level or inside a function,
counts), so a dependency cannot hide in a lazy import.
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
MAX_LINES = 600
MAX_MODULES = 12
#: Modules left long for now (none: the simulator's step kernel and its array layouts were split
#: once the commanded mode landed).
LONG_FOR_NOW: set[str] = set()


def modules(package: str) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of ``package``."""
    root = SRC / package / package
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
