"""Saying on stderr what takes time: a model's first derivation and its kernels' compile.

Every compile still running after 2 s is announced then, with an estimate of its
whole time from the size of its equations (the number of distinct nodes of M, F and
the outputs, at about 0.15 ms each on this project's 2-core reference machine; more under
load, which the notice of the largest models says), and
its time is reported when it ends; a derivation still running after 2 s likewise. A
compile that finds its kernels in the cache, or is quick, says nothing.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time

__all__ = ["delayed_notice", "compile_notice", "estimate_compile_s", "ANNOUNCE_AFTER_S"]

#: announce work that takes (or is expected to take) longer than this
ANNOUNCE_AFTER_S = 2.0
#: seconds per distinct expression node, and a fixed part (the kernels' generation and the
#: import of their module; measured 2026-12-21 on 2 cores, CPU: the Linkage Leg, 1573 nodes,
#: 0.5 s; Jansen's linkage, 3137 nodes, 0.6-0.8 s; planar chains of 8, 16 and 32 links,
#: 3844, 16950 and about 70000 nodes, 0.4, 1.3 and 6.0 s; wall times under load about 2x)
_PER_NODE_S, _FIXED_S = 1.5e-4, 0.4
#: above this estimate a load on the machine adds the most (a 32-link chain: 13.6 s wall)
_LARGE_S = 8.0


def _say(text: str) -> None:
    print(f"bondleg: {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def delayed_notice(what: str, after: float | None = None):
    """Say `what` on stderr if the block is still running after `after` s (default
    :data:`ANNOUNCE_AFTER_S`), and when it ends."""
    after = ANNOUNCE_AFTER_S if after is None else after
    t0 = time.perf_counter()
    said = threading.Event()

    def tell():
        said.set()
        _say(f"{what} ...")

    timer = threading.Timer(after, tell)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if said.is_set():
            _say(f"done in {time.perf_counter() - t0:.1f} s")


def _dag_size(exprs) -> int:
    seen, stack = set(), list(exprs)
    while stack:
        e = stack.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        stack.extend(getattr(e, "args", ()))
    return len(seen)


def estimate_compile_s(system) -> float:
    """Expected seconds to compile a system's kernels (from the size of its equations)."""
    exprs = list(system.M) + list(system.F) + list(system.outputs.values())
    return _FIXED_S + _PER_NODE_S * _dag_size(exprs)


@contextlib.contextmanager
def compile_notice(name: str, system):
    """Announce a kernel compile still running after 2 s, with the estimate; report its time.

    Announced late rather than up front: a compile that finds its kernels in the cache (or
    is quick) says nothing.
    """
    est = estimate_compile_s(system)
    large = ("; a model this large takes longer on a loaded machine" if est > _LARGE_S else "")
    with delayed_notice(f"compiling the kernels of model {name!r} ({len(system.states)} states, "
                        f"{len(system.outputs)} outputs): about {est:.0f} s in all on 2 "
                        f"cores{large} (cached afterwards)"):
        yield
