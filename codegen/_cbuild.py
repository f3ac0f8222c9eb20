"""Finding and running the system C compiler for exported code (FMUs, the C simulator).

The compiler is ``cc`` as given, else ``$CC``, else the first of ``cc``, ``gcc``,
``clang`` on ``PATH``. Every failure is a :class:`~codegen.errors.CodegenError`
that names the compiler and shows the end of its output.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from pathlib import Path

from .errors import CodegenError

__all__ = ["find_compiler", "compile_shared", "compile_executable", "CFLAGS", "SHARED_FLAGS"]

#: Flags for every build: optimised C99 without fast-math (results match the numba kernels).
CFLAGS = ("-O2", "-std=c99", "-Werror=implicit-function-declaration")
#: ... and of every shared library (:func:`compile_shared`; its own flags follow)
SHARED_FLAGS = (*CFLAGS, "-fPIC", "-shared", "-fvisibility=hidden")


def find_compiler(cc: str | None = None) -> list:
    """The C compiler command as an argument list.

    Raises
    ------
    CodegenError
        If ``cc`` (or ``$CC``) names no executable, or no compiler is on ``PATH``.
    """
    if cc is None:
        env = os.environ.get("CC", "").strip()
        if env:
            words = shlex.split(env)
            if not shutil.which(words[0]):
                raise CodegenError(
                    f"no C compiler: `$CC` is {env!r}, which is not an executable; install one "
                    "(e.g. `apt-get install gcc`) or set CC to a compiler")
            return [shutil.which(words[0]), *words[1:]]
        for name in ("cc", "gcc", "clang"):
            path = shutil.which(name)
            if path:
                return [path]
        raise CodegenError(
            "no C compiler found (looked for `cc`, `gcc` and `clang` on PATH and for $CC); "
            "install one, e.g. `apt-get install gcc`, or pass cc=/path/to/compiler")
    words = shlex.split(str(cc))
    path = shutil.which(words[0]) if words else None
    if not path:
        raise CodegenError(
            f"no C compiler: {cc!r} is not an executable; install one (e.g. `apt-get install "
            "gcc`) or name another with --cc / cc=")
    return [path, *words[1:]]


def _run(cmd, what):
    try:
        proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    except OSError as err:
        raise CodegenError(f"cannot run the C compiler `{cmd[0]}` for {what}: {err}") from err
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-20:]
        raise CodegenError(
            f"the C compiler `{cmd[0]}` failed on {what} (exit {proc.returncode}):\n"
            + "\n".join(tail))


def compile_shared(compiler, sources, output: Path, include=(), extra=()) -> Path:
    """Build the shared library ``output`` from ``sources`` (symbols hidden by default)."""
    cmd = [*compiler, *SHARED_FLAGS, *extra]
    for d in include:
        cmd += ["-I", str(d)]
    cmd += [str(s) for s in sources] + ["-o", str(output), "-lm"]
    _run(cmd, f"`{Path(output).name}`")
    return Path(output)


def compile_executable(compiler, sources, output: Path, include=(), extra=()) -> Path:
    """Build the program ``output`` from ``sources``."""
    cmd = [*compiler, *CFLAGS, *extra]
    for d in include:
        cmd += ["-I", str(d)]
    cmd += [str(s) for s in sources] + ["-o", str(output), "-lm"]
    _run(cmd, f"`{Path(output).name}`")
    return Path(output)
