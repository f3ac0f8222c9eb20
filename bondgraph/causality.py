"""Causality assignment: the sequential causality assignment procedure (SCAP).

The result marks, for every bond, the element that *receives effort* on it (the
end that carries the causal stroke). Steps, each followed by propagation
through junctions and two-ports:

1. sources (Se imposes effort, Sf imposes flow);
2. storage elements the user wants as states (integral causality), then those
   the user wants dependent (derivative causality);
3. the remaining storage, integral causality preferred, derivative causality
   where integral would conflict;
4. resistors, resistance causality (flow in, effort out) preferred;
5. any bond still open (zero-order causal loops of the junction structure,
   e.g. closed kinematic chains) is given a causality, which the equation
   derivation resolves by tearing.

Propagation rules: a 0-junction has exactly one bond that imposes effort on it,
a 1-junction exactly one bond that imposes flow on it; a TF/MTF passes effort
through (it receives effort on exactly one port), a GY/MGY receives effort on
both ports or on none. Everything runs on integer indices.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import CausalityConflict, ModelError
from .graph import FrozenGraph

__all__ = ["Causality", "assign_causality"]


@dataclass(frozen=True)
class Causality:
    """The causal strokes of a frozen graph.

    Attributes
    ----------
    effort_in : tuple of int
        Per bond, the index of the element that receives effort (stroke end).
    integral : tuple of int
        Storage elements in integral causality (future states), in element order.
    derivative : tuple of int
        Storage elements in derivative causality (dependent), in element order.
    arbitrary : tuple of int
        Bonds whose causality was chosen freely in step 5 (the zero-order loops).
    """

    effort_in: tuple
    integral: tuple
    derivative: tuple
    arbitrary: tuple = ()

    def receives_effort(self, bond: int, element: int) -> bool:
        return self.effort_in[bond] == element


class _Conflict(Exception):
    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class _State:
    """Assignment with a trail, for tentative choices that may be undone."""

    def __init__(self, fg: FrozenGraph):
        self.fg = fg
        self.eff = [None] * fg.n_bonds
        self.trail: list[int] = []
        self.reason: dict[int, str] = {}

    def mark(self) -> int:
        return len(self.trail)

    def undo(self, mark: int) -> None:
        while len(self.trail) > mark:
            b = self.trail.pop()
            self.eff[b] = None
            self.reason.pop(b, None)

    def set(self, b: int, receiver: int, why: str, queue: list) -> None:
        cur = self.eff[b]
        if cur is None:
            self.eff[b] = receiver
            self.trail.append(b)
            self.reason[b] = why
            t, h = self.fg.bonds[b]
            queue.append(t)
            queue.append(h)
        elif cur != receiver:
            raise _Conflict(self._conflict_message(b, receiver, why))

    def _conflict_message(self, b: int, receiver: int, why: str) -> str:
        fg = self.fg
        prev = self.reason.get(b, "an earlier choice")
        rec_old = fg.elements[self.eff[b]].label
        rec_new = fg.elements[receiver].label
        return (
            f"{fg.bond_label(b)}: {why} requires effort into {rec_new}, but {prev} "
            f"already requires effort into {rec_old}"
        )


def _junction_conflict(fg, j, bonds, what, fix) -> str:
    el = fg.elements[j]
    labels = " and ".join(fg.bond_label(b) for b in bonds[:2])
    return f"{el.label}: {what} by both {labels}; {fix}"


def _propagate(st: _State, queue: list) -> None:
    fg = st.fg
    eff = st.eff
    while queue:
        j = queue.pop()
        el = fg.elements[j]
        inc = fg.incidence[j]
        k = el.kind
        if k == "0" or k == "1":
            # 0: bonds with effort into the junction (setters); 1: bonds with flow into it
            if k == "0":
                setters = [b for b, _ in inc if eff[b] == j]
                done = [b for b, _ in inc if eff[b] is not None and eff[b] != j]
            else:
                setters = [b for b, _ in inc if eff[b] is not None and eff[b] != j]
                done = [b for b, _ in inc if eff[b] == j]
            open_ = [b for b, _ in inc if eff[b] is None]
            var = "effort" if k == "0" else "flow"
            if len(setters) > 1:
                raise _Conflict(
                    _junction_conflict(
                        fg, j, setters, f"its {var} is imposed",
                        "remove one of the sources of that "
                        + var
                        + (", or give a storage element derivative causality, or insert a C or R between them")
                    )
                )
            if len(setters) == 1:
                for b in open_:
                    other = fg.other_end(b, j)
                    recv = other if k == "0" else j
                    st.set(b, recv, f"{el.label} (its {var} is set by {fg.bond_label(setters[0])})", queue)
            elif not open_ and not setters:
                raise _Conflict(
                    _junction_conflict(
                        fg, j, done, f"nothing imposes its {var}; it is demanded",
                        "give one of the storage elements on it integral causality, or add a source"
                    )
                )
            elif len(open_) == 1 and not setters:
                b = open_[0]
                recv = j if k == "0" else fg.other_end(b, j)
                st.set(b, recv, f"{el.label} (the last bond left must set its {var})", queue)
        elif el.is_two_port:
            (b0, s0), (b1, s1) = inc if inc[0][1] > 0 else (inc[1], inc[0])
            r0 = None if eff[b0] is None else (eff[b0] == j)
            r1 = None if eff[b1] is None else (eff[b1] == j)
            through = el.kind in ("TF", "MTF")  # receives effort on exactly one port
            for (ra, _ba), (_rb, bb) in (((r0, b0), (r1, b1)), ((r1, b1), (r0, b0))):
                if ra is None:
                    continue
                want_recv = (not ra) if through else ra
                recv = j if want_recv else fg.other_end(bb, j)
                st.set(bb, recv, f"{el.label} ({'passes effort through' if through else 'gyrates'})", queue)


def assign_causality(
    fg: FrozenGraph,
    states: list | tuple | None = None,
    dependent: list | tuple | None = None,
) -> Causality:
    """Assign causality to a frozen graph with SCAP.

    Parameters
    ----------
    fg : FrozenGraph
    states : list of str, optional
        Storage elements that must be in integral causality (become states).
        Adds to the elements' own ``prefer="state"``.
    dependent : list of str, optional
        Storage elements that must be in derivative causality (dependent).
        Adds to the elements' own ``prefer="dependent"``.

    Returns
    -------
    Causality

    Raises
    ------
    CausalityConflict
        A source pair, a preference or the structure over-determines a junction;
        the message names the junction (or element) and both bonds.
    """
    st = _State(fg)
    queue: list = []
    states = list(states or [])
    dependent = list(dependent or [])
    for nm in states + dependent:
        i = fg.index(nm)
        if not fg.elements[i].is_storage:
            raise ModelError(
                f"{fg.elements[i].label}: only C and I elements can be states or dependent"
            )
    overlap = set(states) & set(dependent)
    if overlap:
        raise ModelError(f"elements {sorted(overlap)} are listed both as states and as dependent; pick one")
    want_state = [fg.index(n) for n in states]
    want_dep = [fg.index(n) for n in dependent]
    for i, el in enumerate(fg.elements):
        if el.is_storage:
            if el.prefer == "state" and i not in want_state and i not in want_dep:
                want_state.append(i)
            elif el.prefer == "dependent" and i not in want_dep and i not in want_state:
                want_dep.append(i)

    def storage_receiver(i: int, integral: bool) -> int:
        b = fg.incidence[i][0][0]
        el = fg.elements[i]
        # I integral receives effort; C integral receives flow (effort into the other end)
        if el.kind == "I":
            return i if integral else fg.other_end(b, i)
        return fg.other_end(b, i) if integral else i

    def run(step):
        try:
            step()
            _propagate(st, queue)
        except _Conflict as c:
            queue.clear()
            raise CausalityConflict(c.message) from None

    # 1. sources
    def sources():
        for i, el in enumerate(fg.elements):
            if el.kind in ("Se", "Sf"):
                b = fg.incidence[i][0][0]
                recv = fg.other_end(b, i) if el.kind == "Se" else i
                st.set(b, recv, f"{el.label} (a source)", queue)

    run(sources)

    # 2. preferences
    for i in want_state:
        el = fg.elements[i]
        b = fg.incidence[i][0][0]

        def pref(i=i, el=el, b=b):
            st.set(b, storage_receiver(i, True), f"{el.label} (wanted as a state: integral causality)", queue)

        try:
            run(pref)
        except CausalityConflict as err:
            raise CausalityConflict(
                f"{err}. {el.label} cannot be a state together with the sources and states chosen "
                f"before it; let it be dependent (prefer='dependent') or choose other states"
            ) from None
    for i in want_dep:
        el = fg.elements[i]
        b = fg.incidence[i][0][0]

        def pref(i=i, el=el, b=b):
            st.set(b, storage_receiver(i, False), f"{el.label} (wanted dependent: derivative causality)", queue)

        try:
            run(pref)
        except CausalityConflict as err:
            raise CausalityConflict(
                f"{err}. {el.label} cannot be dependent with the states chosen; make it a state instead"
            ) from None

    def tentative(b: int, receivers: list, why: list) -> int:
        """Try each receiver in turn; keep the first that propagates without conflict."""
        last = None
        for recv, w in zip(receivers, why):
            m = st.mark()
            try:
                st.set(b, recv, w, queue)
                _propagate(st, queue)
                return recv
            except _Conflict as c:
                queue.clear()
                st.undo(m)
                last = c
        raise CausalityConflict(last.message)

    # 3. the remaining storage: integral preferred
    for i, el in enumerate(fg.elements):
        if el.is_storage:
            b = fg.incidence[i][0][0]
            if st.eff[b] is None:
                tentative(
                    b,
                    [storage_receiver(i, True), storage_receiver(i, False)],
                    [f"{el.label} (integral causality)", f"{el.label} (derivative causality)"],
                )
    # 4. resistors: resistance causality preferred
    for i, el in enumerate(fg.elements):
        if el.kind == "R":
            b = fg.incidence[i][0][0]
            if st.eff[b] is None:
                tentative(
                    b,
                    [fg.other_end(b, i), i],
                    [f"{el.label} (resistance causality)", f"{el.label} (conductance causality)"],
                )
    # 5. open bonds of the junction structure (zero-order loops)
    arbitrary = []
    for b in range(fg.n_bonds):
        if st.eff[b] is None:
            t, h = fg.bonds[b]
            tentative(b, [h, t], [f"{fg.bond_label(b)} (chosen to open a loop)"] * 2)
            arbitrary.append(b)
    _final_check(fg, st.eff)
    integral, derivative = [], []
    for i, el in enumerate(fg.elements):
        if el.is_storage:
            b = fg.incidence[i][0][0]
            is_int = (st.eff[b] == i) if el.kind == "I" else (st.eff[b] != i)
            (integral if is_int else derivative).append(i)
    for i in want_state:
        if i not in integral:
            raise CausalityConflict(f"{fg.elements[i].label}: wanted as a state but ended in derivative causality")
    return Causality(tuple(st.eff), tuple(integral), tuple(derivative), tuple(arbitrary))


def _final_check(fg: FrozenGraph, eff) -> None:
    for j, el in enumerate(fg.elements):
        inc = fg.incidence[j]
        if el.kind == "0":
            n = sum(1 for b, _ in inc if eff[b] == j)
            if n != 1:
                raise CausalityConflict(f"{el.label}: {n} bonds impose its effort (needs exactly one)")
        elif el.kind == "1":
            n = sum(1 for b, _ in inc if eff[b] != j)
            if n != 1:
                raise CausalityConflict(f"{el.label}: {n} bonds impose its flow (needs exactly one)")
        elif el.kind == "Se":
            b = inc[0][0]
            if eff[b] == j:
                raise CausalityConflict(f"{el.label}: an effort source cannot receive effort ({fg.bond_label(b)})")
        elif el.kind == "Sf":
            b = inc[0][0]
            if eff[b] != j:
                raise CausalityConflict(f"{el.label}: a flow source cannot receive flow ({fg.bond_label(b)})")
