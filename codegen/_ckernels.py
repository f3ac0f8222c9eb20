"""A model's kernels built by the system C compiler and loaded with ctypes.

The generated module of a model carries the C text of its kernels
(``C_SOURCES``: ``bl_rhs`` with ``bl_events``, and ``bl_outputs`` apart, with
the signature :data:`codegen._jit.C_KERNEL_SIG`, from the same plan as the numba
kernels). :func:`load_kernels` builds one into a shared library in the kernel
cache, loads it with ctypes, and returns the function addresses, which the
compiled integrators call exactly as they call numba cfuncs.

Why: the C compiler builds a kernel in a fraction of the time numba takes for
the same code (benchmarks/bench_compile.py measures both), and the result is
the same function: both are compiled from the same statements, without
fast-math, with the same libm, so they give the same bits on the same machine
(tests/codegen/test_backends.py checks the two against each other).

Trust. The library is code: it is built only into the private kernel cache
(:func:`codegen.cache.store_binary`), named by the sha256 of the C text, the
compiler's path and version and the flags, with a checksum beside it
(:func:`codegen.cache.load_binary`), and loaded from there only.

Backend choice: ``$BONDLEG_KERNELS`` = ``auto`` (default: C when a compiler is
found, numba otherwise), ``c`` (C or an error) or ``numba``. Optimisation level:
``$BONDLEG_KERNEL_OPT`` = ``auto`` (default: -O1, and -O0 for C text over
:data:`LARGE_C_CHARS`, or :data:`LARGE_OUTPUTS_C_CHARS` for an outputs library, where
-O1 took seconds), ``O0``, ``O1`` or ``O2``.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import warnings

from . import _cbuild, cache
from .errors import CodegenCacheWarning, CodegenError

__all__ = ["backend", "load_kernels", "compiler_identity", "kernel_flags", "KERNEL_CFLAGS",
           "LARGE_C_CHARS", "LARGE_OUTPUTS_C_CHARS", "LARGE_DERIV_C_CHARS", "KERNEL_OPTS",
           "BACKENDS"]

#: Flags of a kernel library: -O1 builds in about half the time of -O2 and the kernels
#: run as fast (benchmarks/bench_compile.py, "flags"); no fast-math, no FMA contraction,
#: so the results are those of the numba kernels (and the same at every level).
KERNEL_CFLAGS = ("-O1", "-std=c99", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared",
                 "-Werror=implicit-function-declaration")
#: C text above this many characters is built at -O0 (``$BONDLEG_KERNEL_OPT`` = ``auto``).
#: gcc's register allocation on one long straight-line function grows faster than its
#: length; measured on planar chains (gcc 12, 2-core Xeon, 2026-12-21, CPU s to build /
#: ns per rhs call, -O1 against -O0): N = 8 (35 kB) 0.33 / 990 against 0.11 / 1690;
#: N = 16 (141 kB) 2.49 / 6700 against 0.26 / 12700; N = 32 (794 kB) -O1 is out of reach
#: of a first result in seconds. The rhs of every shipped model (Jansen's 47 kB, the
#: Linkage Leg's 22 kB) stays below it, at -O1.
LARGE_C_CHARS = 100_000
#: The same for an outputs library (``bl_outputs`` alone): it runs once per output time, not
#: per stage of every step, and is often the largest (every bond's effort and flow).
#: Jansen's outputs, 86 kB: gcc -O1 1.36 s, -O0 0.21 s; the Linkage Leg's, 42 kB, stays -O1.
LARGE_OUTPUTS_C_CHARS = 60_000
#: The same for a derivative kernel the integrators call per step or per stage (``jac``,
#: ``sens``, ``var``: :mod:`codegen.derivatives` builds each kernel in a library of its
#: own). Measured on the Linkage Leg (gcc 12, 2-core Xeon, 2026-12-21, CPU s to build / ns
#: per call in a C loop, -O1 against -O0): ``jac`` (79 kB) 1.3 / 1250 against 0.15 / 2700;
#: ``sens`` of 10 parameters (108 kB) 2.4 / 1730 against 0.21 / 4890. The build is paid once
#: per model and selection (cached); the calls are repaid by heavy use: the 2.2 s more of
#: ``sens`` by about 4,000 runs of the leg swing with sensitivities (0.5 ms each), the 1.2 s
#: of ``jac`` by about 800,000 Jacobians. ``BONDLEG_KERNEL_OPT=O0`` favours the first result.
LARGE_DERIV_C_CHARS = 150_000
#: Values of ``$BONDLEG_KERNEL_OPT``: ``auto`` (-O1, -O0 above :data:`LARGE_C_CHARS`) or
#: a level for every kernel.
KERNEL_OPTS = ("auto", "O0", "O1", "O2")

#: Values of ``$BONDLEG_KERNELS``.
BACKENDS = ("auto", "c", "numba")

_IDENT: dict = {}  # "ident" -> (compiler argv, identity text) or None (no compiler)


def backend() -> str:
    """``"c"`` or ``"numba"``: what ``$BONDLEG_KERNELS`` and the machine give.

    Raises
    ------
    CodegenError
        On an unknown ``$BONDLEG_KERNELS``, or ``c`` without a C compiler.
    """
    want = os.environ.get("BONDLEG_KERNELS", "auto").strip().lower() or "auto"
    if want not in BACKENDS:
        raise CodegenError(f"BONDLEG_KERNELS is {want!r}; use one of {', '.join(BACKENDS)}")
    if want == "numba":
        return "numba"
    if compiler_identity() is None:
        if want == "c":
            raise CodegenError(
                "BONDLEG_KERNELS=c, but no C compiler was found (looked for $CC, cc, gcc, "
                "clang); install one (e.g. `apt-get install gcc`) or unset BONDLEG_KERNELS")
        return "numba"
    return "c"


def compiler_identity():
    """``(argv, identity)`` of the C compiler, or None when there is none (once per process).

    The identity (real path and the first line of ``--version``) is part of every
    library's cache name, so another compiler never loads a stale library.
    """
    if "ident" in _IDENT:
        return _IDENT["ident"]
    try:
        cc = _cbuild.find_compiler()
    except CodegenError:
        _IDENT["ident"] = None
        return None
    try:
        proc = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30)
        version = (proc.stdout or proc.stderr).strip().splitlines()[0] if proc.returncode == 0 \
            else None
    except (OSError, subprocess.SubprocessError, IndexError):
        version = None
    got = None if version is None else (cc, f"{os.path.realpath(cc[0])}|{' '.join(cc[1:])}|"
                                            f"{version}")
    _IDENT["ident"] = got
    return got


def kernel_flags(source: str, hot: bool = True, large: int | None = None) -> tuple:
    """The compiler flags of the library of `source` (:data:`KERNEL_CFLAGS`, the level by
    ``$BONDLEG_KERNEL_OPT`` and the size of the text: :data:`LARGE_C_CHARS` for a library
    with the rhs (`hot`), :data:`LARGE_OUTPUTS_C_CHARS` for the outputs alone, or `large`
    characters when given).

    Raises
    ------
    CodegenError
        On an unknown ``$BONDLEG_KERNEL_OPT``.
    """
    want = os.environ.get("BONDLEG_KERNEL_OPT", "auto").strip() or "auto"
    if want not in KERNEL_OPTS:
        raise CodegenError(f"BONDLEG_KERNEL_OPT is {want!r}; use one of {', '.join(KERNEL_OPTS)}")
    if large is None:
        large = LARGE_C_CHARS if hot else LARGE_OUTPUTS_C_CHARS
    level = ("-O0" if len(source) > large else "-O1") if want == "auto" else f"-{want}"
    return (level, *KERNEL_CFLAGS[1:])


def _library_name(source: str, ident: str, flags: tuple) -> str:
    h = hashlib.sha256()
    for part in (source, ident, " ".join(flags)):
        h.update(part.encode())
        h.update(b"\0")
    return f"bl_{h.hexdigest()[:32]}.so"


def _build(cc, source: str, what: str, flags: tuple):
    def build(out):
        src = out.with_name(out.name + ".c")
        src.write_text(source)
        try:
            cmd = [*cc, *flags, str(src), "-o", str(out), "-lm"]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True)
            except OSError as err:
                raise CodegenError(f"cannot run the C compiler `{cc[0]}` for {what}: {err}") \
                    from None
            if proc.returncode != 0:
                tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-12:])
                raise CodegenError(f"the C compiler `{cc[0]}` failed on the kernels of {what} "
                                   f"(exit {proc.returncode}); this is a bug in codegen, please "
                                   f"report it with the model:\n{tail}")
        finally:
            src.unlink(missing_ok=True)
    return build


def load_kernels(source: str, what: str, functions=("rhs", "events"), large: int | None = None):
    """``(library, addresses)`` of the C kernels ``bl_<f>`` for `functions` in `source`.

    Built into the kernel cache on first use, loaded from there afterwards. A cached
    library that fails to load is rebuilt once, with a :class:`CodegenCacheWarning`.
    `large`: the size of text above which it is built at -O0 (:func:`kernel_flags`).

    Raises
    ------
    CodegenError
        Without a C compiler, or if it fails on the kernels.
    """
    ident = compiler_identity()
    if ident is None:
        raise CodegenError("no C compiler found for the kernels; install one (e.g. "
                           "`apt-get install gcc`) or set BONDLEG_KERNELS=numba")
    cc, text = ident
    flags = kernel_flags(source, hot="rhs" in functions, large=large)
    name = _library_name(source, text, flags)
    path = cache.load_binary(name) or cache.store_binary(name, _build(cc, source, what, flags))
    try:
        return _open(path, functions)
    except (OSError, AttributeError) as err:
        warnings.warn(f"kernel cache entry {path} does not load ({err}); rebuilding it",
                      CodegenCacheWarning, stacklevel=2)
        path.unlink(missing_ok=True)
    path = cache.store_binary(name, _build(cc, source, what, flags))
    try:
        return _open(path, functions)
    except (OSError, AttributeError) as err:
        raise CodegenError(f"the C kernels of {what} built in `{path}` do not load ({err}); "
                           "set BONDLEG_KERNELS=numba to use numba") from None


def _open(path, functions):
    lib = ctypes.CDLL(str(path))
    return lib, [ctypes.cast(getattr(lib, f"bl_{k}"), ctypes.c_void_p).value for k in functions]
