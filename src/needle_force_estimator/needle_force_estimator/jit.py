"""One source, two runtimes: module-level scalar functions run as Python or compiled by numba.

The estimators' recurrences are written once as plain module-level functions that call each other
by their global names. Run as they are, they are the per-sample path (no dispatch overhead). For
the batch path :func:`compile_family` compiles the same code objects with numba, binding the calls
among them to the compiled versions. Each compiled function is a module-level function (no
closure), so numba's on-disk cache (``cache=True``, files in ``__pycache__`` beside the module)
hits in every later process: the JIT compiles once per machine, not once per process. Without
numba the "compiled" functions are the Python ones.
"""

from __future__ import annotations

import types
from collections.abc import Callable, Iterable, Mapping
from typing import Any

try:  # numba is optional: without it the batch kernels run as plain Python
    from numba import njit as _numba_njit
except ImportError:  # pragma: no cover - depends on the environment
    _numba_njit = None  # type: ignore[assignment]

__all__ = ['COMPILED', 'compile_family']

#: True when numba is importable (the batch kernels are compiled).
COMPILED = _numba_njit is not None


def compile_family(namespace: Mapping[str, Any],
                   names: Iterable[str]) -> dict[str, Callable[..., Any]]:
    """Compile the named functions of a module with numba, calls among them compiled too.

    Args:
        namespace: The module's globals (``globals()``), holding the plain functions.
        names: Functions to compile; every function one of them calls by global name must be
            in the list (numba cannot call a plain Python function).

    Returns:
        name -> compiled dispatcher (``njit(cache=True)``), or the plain function without numba.

    """
    wanted = list(names)
    if _numba_njit is None:  # pragma: no cover - depends on the environment
        return {name: namespace[name] for name in wanted}
    # The compiled copies resolve their globals here: the module's, with the family's names
    # bound to the compiled versions (numba reads globals when it compiles, at the first call).
    compiled_globals = dict(namespace)
    family: dict[str, Callable[..., Any]] = {}
    for name in wanted:
        source = namespace[name]
        copy = types.FunctionType(source.__code__, compiled_globals, source.__name__,
                                  source.__defaults__, source.__closure__)
        copy.__qualname__ = source.__qualname__
        copy.__module__ = source.__module__
        copy.__doc__ = source.__doc__
        family[name] = _numba_njit(cache=True)(copy)
    compiled_globals.update(family)
    return family
