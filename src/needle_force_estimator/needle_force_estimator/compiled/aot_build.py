"""Building the AOT extension at install time (``tools/setup.sh`` step 5; needs numba).

Kept apart from :mod:`.aot` (the loader every process imports): this module imports the kernel
modules it compiles, which import :mod:`.jit`, which imports :mod:`.aot`.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import jit
from .aot import ENTRY_POINTS, EXTENSION, source_digest, symbol

__all__ = ['build']


def _digest_function(value: int) -> Callable[[], int]:
    def digest() -> int:
        return value
    return digest


def build(output_dir: str | Path) -> Path:
    """Compile :data:`ENTRY_POINTS` into ``output_dir/_aot_kernels*.so`` (numba needed).

    The functions come from the kernel modules' families (:func:`.jit.compile_family`'s lists)
    compiled by numba as the JIT compiles them; the extension stores :func:`source_digest` of
    the sources beside ``output_dir`` (the estimator package's, ``output_dir`` its ``compiled``
    folder: the installed modules). The file is written under a temporary name and renamed into
    place.

    Returns:
        The extension's path.

    """
    from numba.core.errors import NumbaPendingDeprecationWarning
    from numba.pycc import CC

    from ..core import cutting_kernel, friction_kernels, observer

    out = Path(output_dir)
    if out.resolve() != Path(__file__).parent.resolve():
        raise ValueError(f'{out}: the extension must go beside the modules it is built from '
                         f'({Path(__file__).parent})')
    modules = {'friction_kernels': friction_kernels, 'observer': observer,
               'cutting_kernel': cutting_kernel}
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', NumbaPendingDeprecationWarning)
        cc = CC(EXTENSION, source_module=__name__)
    cc.output_dir = str(out)
    for module, entries in ENTRY_POINTS.items():
        namespace = vars(modules[module])
        family = jit.numba_family(namespace, jit.FAMILIES[namespace['__name__']])
        for name, signature in entries.items():
            dispatcher: Any = family[name]  # numba's: the Python function it compiles
            cc.export(symbol(module, name), signature.numba())(dispatcher.py_func)
    cc.export('source_digest', 'i8()')(_digest_function(source_digest(out.parent)))
    final = out / cc.output_file
    with tempfile.NamedTemporaryFile(dir=out, prefix=f'.{EXTENSION}-', suffix='.so',
                                     delete=False) as temporary:
        pass
    try:
        cc.output_file = Path(temporary.name).name
        cc.compile()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary.name, 0o755 & ~umask)  # readable by all, as the modules beside it
        os.replace(temporary.name, final)
    finally:
        Path(temporary.name).unlink(missing_ok=True)
    return final
