"""The decorators of a generated kernel module, without importing numba on import.

A generated module (:func:`codegen.generate.generate_module`) holds the model's kernels
twice: as C text (``C_SOURCES``, built by the system C compiler) and as numba Python.
With a C compiler the numba versions are not needed to run the model, and importing
numba costs about 0.2 s of a first result (and loading anything compiled by it 0.5 s
more). So the module imports its decorators from here: :func:`leaf_kernel` only notes
the function, and :func:`materialize` compiles the noted functions (numba dispatchers,
lazily compiled as before) and binds numba's ``carray`` and :func:`codegen._jit.stack_array`
in the module when something asks for the numba kernels
(:attr:`codegen.CompiledModel.kernels`, the numba backend, the numba cfuncs).

numba reads a kernel's globals when it compiles it, so every noted function and both
intrinsics are replaced in the module's namespace before any of them is compiled.
"""

from __future__ import annotations

import threading

__all__ = ["leaf_kernel", "carray", "stack_array", "materialize", "PENDING"]

#: the module global that lists the functions :func:`leaf_kernel` noted
PENDING = "__bl_pending_kernels__"
_LOCK = threading.Lock()


class _Intrinsic:
    """Stands for a numba intrinsic until :func:`materialize` binds the real one."""

    def __init__(self, name: str):
        self.name = name

    def __call__(self, *args, **kwargs):
        raise RuntimeError(f"codegen: {self.name} is a numba intrinsic; the kernel module was "
                           "used before codegen._lazyjit.materialize() compiled it")

    def __repr__(self) -> str:
        return f"<codegen._lazyjit placeholder for {self.name}>"


carray = _Intrinsic("carray")
stack_array = _Intrinsic("stack_array")


def leaf_kernel(fn):
    """Note ``fn`` for :func:`codegen._jit.leaf_kernel`; return it unchanged for now."""
    fn.__globals__.setdefault(PENDING, []).append(fn.__name__)
    return fn


def materialize(mod):
    """Make `mod`'s noted functions numba leaf kernels (once; thread-safe); return `mod`."""
    if PENDING not in mod.__dict__:
        return mod
    with _LOCK:
        names = mod.__dict__.get(PENDING)
        if names is None:
            return mod
        from . import _jit

        ns = mod.__dict__
        if isinstance(ns.get("carray"), _Intrinsic):
            ns["carray"] = _jit.carray
        if isinstance(ns.get("stack_array"), _Intrinsic):
            ns["stack_array"] = _jit.stack_array
        for name in names:
            ns[name] = _jit.leaf_kernel(ns[name])
        del ns[PENDING]
    return mod
