"""The batch kernels compiled ahead of time: one extension built at install, no numba at run.

Even when every kernel comes from numba's on-disk cache, the first JIT call of a process pays
numba's own start-up (its type registries, llvmlite, scipy's BLAS check; figures in
docs/models.md, "Lab notes"). :func:`.aot_build.build` compiles the kernels' entry points
listed in :data:`ENTRY_POINTS` (from the same function code :func:`.jit.compile_family`
compiles, with the same calls among them) with ``numba.pycc`` into one C extension,
``_aot_kernels``, beside the installed modules (``tools/setup.sh`` step 5). A process that
finds it, and finds it built from the kernel modules' present sources, runs the kernels from it
and never imports numba.

The extension holds a digest of the sources (:data:`SOURCES`) it was built from; :func:`available`
compares it with the digest of the files beside it and refuses a stale
build (the sources were edited after it), so the kernels fall back to the JIT. The AOT functions
convert scalar arguments as ``float()``/``int()``/``bool()`` do but take an array's memory as it
is, checking only its item size (an int64 array read as float64, a strided one as contiguous, a
2-D one as 1-D: garbage or a crash); the wrappers :func:`extension` returns check every array
argument's dtype, dimensions, C layout (and, for an array the kernel writes, that it is writable)
and raise ``TypeError`` naming the argument: a call the JIT would have compiled
a new specialisation for is an error here, never a wrong result.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = ['ENTRY_POINTS', 'EXTENSION', 'SOURCES', 'Array', 'Signature', 'available',
           'extension', 'source_digest', 'status', 'symbol']

#: The extension module's name (in this package, ``compiled``).
EXTENSION = '_aot_kernels'
#: Module files, relative to the estimator package, whose code the extension compiles (their
#: digest is stored in it at build).
SOURCES = ('core/friction_kernels.py', 'core/observer.py', 'core/cutting_kernel.py',
           'compiled/jit.py', 'compiled/aot.py', 'compiled/aot_build.py')
_DTYPES = {'f8': np.dtype(np.float64), 'i8': np.dtype(np.int64), 'i1': np.dtype(np.int8),
           'b1': np.dtype(np.bool_)}


class Array(NamedTuple):
    """An array argument: numba dtype code, dimensions, C layout; ``written`` by the kernel."""

    dtype: str
    ndim: int
    written: bool = False

    def numba(self) -> str:
        """The numba type string (C layout), e.g. ``f8[:, ::1]``."""
        return f"{self.dtype}[{', '.join([':'] * (self.ndim - 1) + ['::1'])}]"

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` is an array the compiled function reads (and writes) correctly."""
        return (isinstance(value, np.ndarray) and value.dtype == _DTYPES[self.dtype]
                and value.ndim == self.ndim and value.flags.c_contiguous
                and (value.flags.writeable or not self.written))


class Signature(NamedTuple):
    """An exported entry point: numba result type and argument types (scalar codes or Array)."""

    result: str
    args: tuple[str | Array, ...]

    def numba(self) -> str:
        """The numba signature string, e.g. ``void(f8[::1], i8)``."""
        args = ', '.join(a.numba() if isinstance(a, Array) else a for a in self.args)
        return f'{self.result}({args})'


_IN1 = Array('f8', 1)
_OUT1 = Array('f8', 1, written=True)
_OUT2 = Array('f8', 2, written=True)
_FLAGS = Array('i1', 1, written=True)
_F8 = 'f8'

#: Kernel module -> function -> signature: every compiled function the batch path calls (with
#: the arrays its callers pass: 1-D float64 inputs, C-contiguous; see friction.py, observer.py,
#: cutting.py). A family's other functions run as Python in a process that uses the extension.
ENTRY_POINTS: Mapping[str, Mapping[str, Signature]] = {
    'friction_kernels': {
        # stamps, velocities, lengths, rotations, state, params, out (n, 5), flags
        '_kernel': Signature('void', (_IN1, _IN1, _IN1, _IN1, _OUT1, _IN1, _OUT2, _FLAGS)),
        # stamps, velocities, positions, lengths, rotations, state, params, out (n, 6), flags
        '_kernel_displacement': Signature('void', (_IN1, _IN1, _IN1, _IN1, _IN1, _OUT1, _IN1,
                                                   _OUT2, _FLAGS)),
        # the same for H hypotheses: ..., states (H, 10), params (H, 19), out (H, n, 6),
        # flags (H, n)
        '_bank_displacement': Signature('void', (_IN1, _IN1, _IN1, _IN1, _IN1,
                                                 Array('f8', 2, written=True), Array('f8', 2),
                                                 Array('f8', 3, written=True),
                                                 Array('i1', 2, written=True))),
        # the live per-sample update: (z, last_stamp, initialized, last_position, x_t, u, w,
        # stamp, v, position, length, model, 11 model parameters, k_t, c_t, deadband,
        # rate_by_step, engaged_length, velocity_tau, zt, last_rotation, wt, rotation, radius)
        # -> (status, 11 floats)
        '_sample_displacement': Signature(
            'Tuple((i8, f8, f8, f8, f8, f8, f8, f8, f8, f8, f8, f8))',
            (_F8, _F8, 'b1', *[_F8] * 8, 'i8', *[_F8] * 14, 'b1', _F8, _F8, *[_F8] * 5)),
    },
    'observer': {
        # stamps, positions, state, gains, out (n, 4), flags
        '_observer_kernel': Signature('void', (_IN1, _IN1, _OUT1, _IN1, _OUT2, _FLAGS)),
        # x, cutoff, step, pad, exact_start, exact_end -> filtered x
        '_lowpass_filtfilt': Signature('f8[::1]', (_IN1, _F8, _F8, 'i8', 'b1', 'b1')),
    },
    'cutting_kernel': {
        # inputs (n, 7), stale, params, state, smoothing ring, recent (m, 4), out_f (n, 7),
        # out_i (n, 5), punctures -> puncture count
        '_cutting_kernel': Signature('i8', (Array('f8', 2), Array('b1', 1), _IN1, _OUT1, _OUT1,
                                            _OUT2, _OUT2, Array('i8', 2, written=True), _OUT1)),
        # the tissue bank: samples (n, 7), forces (H, n), log prior, params, state,
        # hypotheses (H, 5), evidence (H, n), weights (H, n), out (n, 3)
        '_bank_kernel': Signature('void', (Array('f8', 2), Array('f8', 2), _IN1, _IN1, _OUT1,
                                           _OUT2, _OUT2, _OUT2, _OUT2)),
    },
}


def symbol(module: str, name: str) -> str:
    """The extension's symbol of a kernel module's entry point."""
    return f'{module}__{name.lstrip("_")}'


def source_digest(directory: Path | None = None) -> int:
    """A 60-bit digest of :data:`SOURCES` under ``directory`` (default: the estimator package)."""
    where = directory if directory is not None else Path(__file__).parent.parent
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update(name.encode() + b'\0' + (where / name).read_bytes() + b'\0')
    return int(digest.hexdigest()[:15], 16)


_STATUS = ['not looked for']


@functools.cache
def _load() -> Any:
    """The extension module if present and built from the present sources, else None."""
    try:
        module = importlib.import_module(f'{__package__}.{EXTENSION}')
    except ImportError as error:
        _STATUS[0] = f'absent ({error})'
        return None
    try:
        present = source_digest()
    except OSError as error:  # a source missing beside the extension: nothing to compare
        _STATUS[0] = f'unverifiable ({error})'
        return None
    built = module.source_digest()
    if built != present:
        _STATUS[0] = (f'stale: built from sources with digest {built:015x}, present '
                      f'{present:015x} (re-run tools/setup.sh)')
        return None
    _STATUS[0] = f'loaded ({Path(module.__file__ or EXTENSION).name})'
    return module


def status() -> str:
    """Whether the extension was loaded, and if not why (absent, stale)."""
    return _STATUS[0]


def _guarded(function: Callable[..., Any], plain: Callable[..., Any],
             signature: Signature) -> Callable[..., Any]:
    """``function`` behind a check of its array arguments (see the module docstring)."""
    names = plain.__code__.co_varnames[:plain.__code__.co_argcount]
    arrays = [(i, spec) for i, spec in enumerate(signature.args) if isinstance(spec, Array)]
    count = len(signature.args)

    def call(*args: Any) -> Any:
        if len(args) != count:
            raise TypeError(f'{plain.__qualname__}() takes {count} arguments ({len(args)} given)')
        for i, spec in arrays:
            if not spec.accepts(args[i]):
                value = args[i]
                got = (f'{value.dtype} {value.ndim}-D, '
                       f"{'C' if value.flags.c_contiguous else 'non-C'}-contiguous"
                       f"{'' if value.flags.writeable else ', read-only'}"
                       if isinstance(value, np.ndarray) else type(value).__name__)
                raise TypeError(
                    f'{plain.__qualname__}: argument {names[i]!r} must be a '
                    f"{'writable ' if spec.written else ''}C-contiguous {_DTYPES[spec.dtype]} "
                    f'{spec.ndim}-D array (AOT signature {signature.numba()}), '
                    f'got {got}')
        return function(*args)

    call.__name__ = plain.__name__
    call.__qualname__ = plain.__qualname__
    call.__doc__ = plain.__doc__
    return call


def available() -> bool:
    """Whether this process uses the extension: present, not stale, not disabled.

    ``NEEDLE_FORCE_ESTIMATOR_NO_AOT=1`` disables it (the JIT's tests and warm-up).
    """
    if os.environ.get('NEEDLE_FORCE_ESTIMATOR_NO_AOT') == '1':
        _STATUS[0] = 'disabled (NEEDLE_FORCE_ESTIMATOR_NO_AOT=1)'
        return False
    return _load() is not None


def extension(module: str, namespace: Mapping[str, Any]) -> dict[str, Callable[..., Any]]:
    """The AOT entry points of a kernel module (name -> checked function); needs :func:`available`.

    Args:
        module: The kernel module's name in this package, e.g. ``'observer'``.
        namespace: The module's globals, holding the plain functions (for names in errors).

    """
    loaded = _load()
    if loaded is None:
        raise RuntimeError(f'the AOT kernels are not available: {status()}')
    return {name: _guarded(getattr(loaded, symbol(module, name)), namespace[name], signature)
            for name, signature in ENTRY_POINTS.get(module, {}).items()}
