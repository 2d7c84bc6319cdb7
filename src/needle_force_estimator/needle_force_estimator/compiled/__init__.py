"""How the cores' kernels run: one source, three runtimes (AOT extension, numba JIT, Python).

- `jit`: :func:`~.jit.compile_family` and the process's :data:`~.jit.BACKEND`.
- `aot`: the ahead-of-time extension's entry points, its loader and staleness check.
- `aot_build`: building the extension at install time (``tools/setup.sh``; needs numba).
"""
