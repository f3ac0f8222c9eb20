"""Light data types of codegen (no sympy or numba import)."""

from __future__ import annotations

from dataclasses import dataclass

from .errors import CodegenError

__all__ = ["EventSpec", "dependency_order"]


@dataclass(frozen=True)
class EventSpec:
    """An event function ``g(x, u, p, t) = 0`` given at compile time.

    Parameters
    ----------
    name : str
    expr : sympy.Expr or str
        In the system's state, input, parameter and output names, rates and ``t``.
    terminal : bool
        Default: stop the integration at the first root.
    direction : int
        Default: -1 (falling zero crossings only), +1 (rising), 0 (both).
    """

    name: str
    expr: object
    terminal: bool = False
    direction: int = 0


def dependency_order(deps: dict) -> list:
    """The keys of `deps` (name -> the names it depends on), each after its dependencies.

    Dependencies that are not keys are ignored (numeric defaults); the order is otherwise
    that of `deps` and of each name's list, so it is reproducible.

    Raises
    ------
    CodegenError
        On a cycle, naming a parameter on it.
    """
    order, done, busy = [], set(), set()

    def visit(name):
        if name in done:
            return
        if name in busy:
            raise CodegenError(
                f"derived parameter defaults form a cycle through `{name}`; give one of them "
                "a numeric default")
        busy.add(name)
        for d in deps[name]:
            if d in deps:
                visit(d)
        busy.discard(name)
        done.add(name)
        order.append(name)

    for name in deps:
        visit(name)
    return order
