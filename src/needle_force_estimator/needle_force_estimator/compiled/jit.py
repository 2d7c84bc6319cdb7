"""One source, three runtimes: module-level scalar functions run as Python, AOT- or JIT-compiled.

The estimators' recurrences are written once as plain module-level functions that call each other
by their global names. Run as they are, they are the per-sample path (no dispatch overhead). For
the batch path :func:`compile_family` returns compiled versions of the same code, from the first
of:

1. ``'aot'``: the extension :mod:`.aot` builds at install time (``tools/setup.sh`` step 5) from
   these functions, if it is present and was built from the present sources. Only the entry
   points the batch path calls (:data:`.aot.ENTRY_POINTS`) are in it; numba is never imported,
   so a process pays no numba start-up (docs/models.md, "Lab notes").
2. ``'jit'``: numba, compiling the same code objects with the calls among them bound to the
   compiled versions. Each compiled function is a module-level function (no closure), so numba's
   on-disk cache (``cache=True``, files in ``__pycache__`` beside the module) hits in every later
   process: the JIT compiles once per machine (setup.sh warms it up), not once per process.
3. ``'python'``: without numba, the "compiled" functions are the plain ones.

:data:`BACKEND` says which one this process uses; ``NEEDLE_FORCE_ESTIMATOR_NO_AOT=1`` skips 1.
"""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from . import aot

__all__ = ['BACKEND', 'COMPILED', 'FAMILIES', 'compile_family', 'numba_family']

#: Kernel module (its ``__name__``) -> the names of its family, as passed to compile_family.
FAMILIES: dict[str, tuple[str, ...]] = {}


def _backend() -> str:
    if aot.available():
        return 'aot'
    return 'jit' if importlib.util.find_spec('numba') is not None else 'python'


#: How the batch kernels run in this process: 'aot', 'jit' or 'python' (see the module docstring).
BACKEND = _backend()
#: True when the batch kernels are compiled (AOT or numba).
COMPILED = BACKEND != 'python'


def numba_family(namespace: Mapping[str, Any],
                 names: Iterable[str]) -> dict[str, Callable[..., Any]]:
    """The named functions compiled by numba (``njit(cache=True)``), calls among them compiled."""
    from numba import njit  # only here: a process on the AOT kernels never imports numba

    # The compiled copies resolve their globals here: the module's, with the family's names
    # bound to the compiled versions (numba reads globals when it compiles, at the first call).
    compiled_globals = dict(namespace)
    family: dict[str, Callable[..., Any]] = {}
    for name in names:
        source = namespace[name]
        copy = types.FunctionType(source.__code__, compiled_globals, source.__name__,
                                  source.__defaults__, source.__closure__)
        copy.__qualname__ = source.__qualname__
        copy.__module__ = source.__module__
        copy.__doc__ = source.__doc__
        family[name] = njit(cache=True)(copy)
    compiled_globals.update(family)
    return family


def compile_family(namespace: Mapping[str, Any],
                   names: Iterable[str]) -> dict[str, Callable[..., Any]]:
    """Compile the named functions of a module, calls among them compiled too.

    Args:
        namespace: The module's globals (``globals()``), holding the plain functions.
        names: Functions to compile; every function one of them calls by global name must be
            in the list (numba cannot call a plain Python function).

    Returns:
        name -> compiled function: with :data:`BACKEND` ``'aot'`` the extension's (argument
        arrays checked, see :mod:`.aot`) for its entry points and the plain functions for the
        rest; ``'jit'`` numba dispatchers (compiled or loaded from the cache at the first
        call); ``'python'`` the plain functions.

    """
    wanted = tuple(names)
    FAMILIES[namespace['__name__']] = wanted
    if BACKEND == 'aot':
        exported = aot.extension(namespace['__name__'].rpartition('.')[2], namespace)
        return {name: exported.get(name, namespace[name]) for name in wanted}
    if BACKEND == 'jit':
        return numba_family(namespace, wanted)
    return {name: namespace[name] for name in wanted}
