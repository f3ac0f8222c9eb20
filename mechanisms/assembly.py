"""Consistent configurations of a mechanism: Newton on the loops, assembly modes, the rates
from ``J qdot = 0``, the choice of states, and the checks of a given state against the loops.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from functools import cached_property

import numpy as np
import sympy as sp

from bondgraph.errors import ModelError

from .kinematics import CoordinateChoice, choose_coordinates
from .parts import (
    Assembly,
    InconsistentInitialState,
    InitialState,
)
from .parts import suggest as _suggest

__all__ = ["AssemblyMixin"]


class AssemblyMixin:
    """The position level of :class:`~mechanisms.mechanism.Mechanism` with numbers."""

    # ------------------------------------------------------------------ numbers and assembly
    def numeric(self, params: dict | None = None):
        """The numeric kinematics (:class:`~mechanisms.kinematics.NumericKinematics`) at `params`."""
        vals = self.param_values(params)
        key = tuple(vals.values())
        cache = self.__dict__.setdefault("_numeric_cache", {})
        if key not in cache:
            if len(cache) > 16:
                cache.clear()
            cache[key] = self.kinematics.numeric(vals)
        return cache[key]

    def _value(self, raw, pv, path):
        e = self._parse(raw, self._param_names(), path)
        v = e.xreplace({sp.Symbol(k, real=True): x for k, x in pv.items()})
        try:
            return float(v)
        except TypeError:
            raise self._err(path, f"{raw!r} is not a number with the parameters given") from None

    def _initial(self, name):
        if name is None:
            if not self.initial_list:
                return InitialState()
            return next((s for s in self.initial_list if s.name == "default"), self.initial_list[0])
        for s in self.initial_list:
            if s.name == name:
                return s
        names = [s.name for s in self.initial_list]
        raise ModelError(f"mechanism {self.name!r}: no initial state {name!r}{_suggest(name, names)}"
                         f"; its initial states: {', '.join(names) or '(none)'}")

    def _assemble_q(self, given: dict, guess: dict, modes: dict, nk, where="assemble"):
        """Positions: Newton from the guess; the branch per `modes`; multi-start if needed."""
        kin = self.kinematics
        n = nk.n
        q0 = np.zeros(n)
        for k, v in guess.items():
            q0[kin.coord_index[k]] = v
        for k, v in given.items():
            q0[kin.coord_index[k]] = v
        free = [i for i in range(n) if kin.coordinates[i].name not in given]
        mode_joints = {}
        for jn, mode in modes.items():
            if jn not in self._joint_index:
                raise ModelError(f"{where}: assembly mode for {jn!r}: no joint of that name"
                                 f"{_suggest(jn, self._joint_index)}")
            i = self._joint_index[jn]
            if not self.joints[i].kind.has_angle:
                raise ModelError(f"{where}: assembly mode for {jn!r}: only revolute joints have "
                                 f"an elbow")
            nk.elbow_loop(i)
            mode_joints[i] = mode

        def mode_ok(q):
            bad = []
            for i, mode in mode_joints.items():
                s = nk.elbow(i, q)
                if abs(s) < 1e-12 * nk.length_scale ** 2 or (s > 0) != (mode == "elbow-up"):
                    bad.append(i)
            return bad

        rng = np.random.default_rng(12345)
        starts = [q0]
        tried = 0
        best = None
        while starts and tried < 80:
            start = starts.pop(0)
            tried += 1
            q, res, ok = nk.solve(start, free)
            if ok:
                bad = mode_ok(q)
                if not bad:
                    return q, res
                if best is None:
                    best = (q, res, bad)
                if tried < 8:
                    qr = q.copy()
                    for i in bad:
                        qr = nk.reflect_guess(i, qr)
                    starts.insert(0, qr)
            if not starts:
                qs = q0.copy()
                qs[free] = q0[free] + rng.uniform(-math.pi, math.pi, len(free))
                starts.append(qs)
        if best is not None:
            i = best[2][0]
            raise ModelError(
                f"{where}: no assembly with joint {self.joint_names[i]!r} "
                f"{mode_joints[i]} was found from {tried} starting points; the loop may not "
                f"close in that mode at the coordinates given (give a guess, or the other mode)")
        loops = ", ".join(f"`{lp.name}`" for lp in kin.loops)
        given_s = ", ".join(f"{k} = {v:g}" for k, v in given.items()) or "(none)"
        raise ModelError(
            f"{where}: the loops ({loops}) do not close at the coordinates given ({given_s}): "
            f"Newton found no assembly from {tried} starting points (smallest residual "
            f"{nk.solve(q0, free)[1]:.3g}); check the lengths and the given angles")

    def assemble(self, values: dict | None = None, *, params: dict | None = None,
                 assembly: dict | None = None, guess: dict | None = None,
                 initial: str | None = None) -> Assembly:
        """A consistent configuration from the coordinates given.

        Parameters
        ----------
        values : dict
            Coordinates (``crank_theta``, ``robot_x``), rates (``crank_omega``,
            ``robot_vx``) or spring/contact states (``q_<spring>``), numbers or
            expressions of parameters. Coordinates not given are solved from the
            loops (Newton); floating-base positions not given start at 0. Rates
            of given coordinates default to 0; the rates of solved coordinates
            follow from ``J qdot = 0``. Joint springs start at ``angle - rest``,
            contacts at ``point - anchor``.
        params : dict, optional
            Parameter overrides.
        assembly : dict, optional
            ``{joint: "elbow-up" | "elbow-down"}`` (see :mod:`mechanisms.kinematics`).
        guess : dict, optional
            Starting values of coordinates for Newton (pick the branch near them).
        initial : str, optional
            Start from this named initial state (its values, modes and guess,
            updated by the arguments).

        Returns
        -------
        Assembly

        Raises
        ------
        ModelError
            Unknown names, no assembly, or coordinates that the loops leave undetermined.
        """
        st = self._initial(initial) if initial is not None or values is None else InitialState()
        where = f"mechanism {self.name!r}: assemble" + (f" ({self._where(st.path)})" if st.path else "")
        pv = self.param_values(params)
        nk = self.numeric(params)
        kin = self.kinematics
        raw = dict(st.values)
        raw.update(values or {})
        modes = dict(st.assembly)
        modes.update(assembly or {})
        graw = dict(st.guess)
        graw.update(guess or {})
        coord_names = {c.name for c in kin.coordinates}
        rate_of = {c.rate: c.name for c in kin.coordinates}
        cstates = self._c_states()
        given, rates, cvals = {}, {}, {}
        for k, v in raw.items():
            x = self._value(v, pv, f"{st.path}.{k}" if st.path else f"values.{k}")
            if k in coord_names:
                given[k] = x
            elif k in rate_of:
                rates[k] = x
            elif k in cstates:
                cvals[k] = x
            else:
                known = [*(c.name for c in kin.coordinates), *rate_of, *cstates]
                at = (self._where(f"{st.path}.{k}") if st.path and k in st.values and
                      k not in (values or {}) else where)
                raise ModelError(f"{at}: {k!r} is not a coordinate, rate or spring state of "
                                 f"{self.name!r}{_suggest(k, known)}; they are: {', '.join(known)}")
        gs = {}
        for k, v in graw.items():
            if k not in coord_names:
                at = self._where(f"{st.path}.guess.{k}") if k in st.guess else where
                raise ModelError(f"{at}: guess {k!r} is not a coordinate{_suggest(k, coord_names)}; "
                                 f"the coordinates: {', '.join(c.name for c in kin.coordinates)}")
            gs[k] = self._value(v, pv, f"{st.path}.guess.{k}")
        for r in kin.roots:  # floating bases start at the origin unless given
            for ax in "xy":
                given.setdefault(f"{r}_{ax}", 0.0)
        q, res = self._assemble_q(given, gs, modes, nk, where)
        free = [i for i, c in enumerate(kin.coordinates) if c.name not in given]
        J = nk.jac(q)
        if free:
            sv = np.linalg.svd(J[:, free], compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * max(1.0, sv[0] if sv.size else 1.0)))
            if rank < len(free):
                names = [kin.coordinates[i].name for i in free]
                raise ModelError(
                    f"{where}: under-determined: the loops fix {rank} of the {len(free)} "
                    f"coordinates not given ({', '.join(names)}); give {len(free) - rank} more of "
                    f"them (the independent ones are "
                    f"{', '.join(self.coordinate_choice.independent)})")
        # rates
        qd = np.zeros(nk.n)
        known_r = []
        for i, c in enumerate(kin.coordinates):
            if c.rate in rates:
                if i in free:
                    raise ModelError(
                        f"{where}: {c.rate!r} is the rate of {c.name!r}, which the loops solve; "
                        f"give the rates of the given coordinates instead")
                qd[i] = rates[c.rate]
            if i not in free:
                known_r.append(i)
        if free and nk.n_rows:
            rhs = -J[:, known_r] @ qd[known_r]
            sol, *_ = np.linalg.lstsq(J[:, free], rhs, rcond=None)
            qd[free] = sol
        coords = {c.name: float(q[i]) for i, c in enumerate(kin.coordinates)}
        ratesd = {c.rate: float(qd[i]) for i, c in enumerate(kin.coordinates)}
        # spring and contact states
        states = dict(coords)
        choice = self.coordinate_choice
        for c in kin.coordinates:
            if c.name in choice.independent:
                states[c.rate] = ratesd[c.rate]
        for k, (kind, part) in cstates.items():
            if k in cvals:
                states[k] = cvals[k]
            elif kind == "spring":
                j = self.joints[self._joint_index[part.joint]]
                a, b = j.a.split(".")[0], j.b.split(".")[0]
                ang = nk.angle(b, q) - nk.angle(a, q)
                states[k] = ang - self._value(part.rest, pv, f"{part.path}.rest")
            else:
                c, ax = part
                body, pt = c.point.split(".")
                p = nk.point(body, pt, q)
                if c.anchor is None:
                    states[k] = 0.0
                else:
                    anc = [self._value(c.anchor[i], pv, f"{c.path}.anchor[{i}]") for i in range(2)]
                    states[k] = float(p["xy".index(ax)] - anc["xy".index(ax)])
        found = {}
        for lp in kin.loops:
            for i, _ in lp.cycle:
                if i is not None and i >= 0 and self.joints[i].kind.has_angle \
                        and self.joint_names[i] not in found:
                    try:
                        s = nk.elbow(i, q)
                    except ModelError:
                        continue
                    found[self.joint_names[i]] = "elbow-up" if s > 0 else "elbow-down"
        return Assembly(coords, ratesd, states, float(res), found)

    def _c_states(self) -> dict:
        """``{state name: ("spring", Spring) | ("contact", (Contact, axis))}``."""
        out = {}
        for s, nm in zip(self.springs, self._names_of["springs"]):
            if s.joint is not None:
                out[s.state or f"q_{nm}"] = ("spring", s)
        for c, nm in zip(self.contacts, self._names_of["contacts"]):
            for ax in "xy":
                out[f"q_{nm}_{ax}"] = ("contact", (c, ax))
        return out

    def initial_state(self, name: str | None = None, params: dict | None = None) -> dict:
        """The states ``{name: value}`` of a named initial state, assembled (default: the default)."""
        return self.assemble(params=params, initial=self._initial(name).name
                             if self.initial_list else None).states

    @property
    def initial_state_names(self) -> tuple:
        return tuple(s.name for s in self.initial_list) or ("default",)

    def initial_states(self, params: dict | None = None) -> dict:
        """``{name: {state: value}}`` of every named initial state, assembled."""
        return {n: self.initial_state(n, params) for n in self.initial_state_names}

    def loop_residuals(self, x, params: dict | None = None, state_names=None) -> dict:
        """``{row: value}`` of every loop residual at the state `x` (dict, or array with names)."""
        kin = self.kinematics
        if isinstance(x, Mapping):
            d = dict(x)
        else:
            if state_names is None:
                raise ModelError(f"mechanism {self.name!r}: an array state needs `state_names`")
            x = np.asarray(x, dtype=float)
            d = dict(zip(state_names, x))
        missing = [c.name for c in kin.coordinates if c.name not in d]
        if missing:
            raise ModelError(f"mechanism {self.name!r}: the state lacks the coordinates {missing}")
        q = np.array([float(d[c.name]) for c in kin.coordinates])
        return self.numeric(params).residuals(q)

    def check_initial_state(self, x, params: dict | None = None, tol: float = 1e-9,
                            state_names=None) -> dict:
        """Refuse a state whose loops are open by more than `tol` (m, or rad for angle rows).

        Returns the residuals ``{row: value}`` when every one is within `tol`.

        Raises
        ------
        InconsistentInitialState
            Naming the loop, its bodies, the residual and what to do.
        """
        res = self.loop_residuals(x, params, state_names)
        if not res:
            return res
        row, worst = max(res.items(), key=lambda kv: abs(kv[1]))
        if abs(worst) > tol or not math.isfinite(worst):
            lp = next(lp for lp in self.kinematics.loops if row in lp.rows)
            unit = "rad" if row.endswith("_angle") else "m"
            raise InconsistentInitialState(
                f"mechanism {self.name!r}: the initial state does not close loop `{lp.name}` "
                f"(bodies {', '.join(lp.bodies)}): residual `{row}` = {worst:.3g} {unit} exceeds "
                f"the tolerance {tol:g}; assemble a consistent state (Mechanism.assemble, or a "
                f"named initial state of the model) instead of setting the angles by hand")
        return res

    # ------------------------------------------------------------------ the choice of states
    @cached_property
    def coordinate_choice(self) -> CoordinateChoice:
        """The independent coordinates (states) and dependent ones (see :func:`choose_coordinates`)."""
        kin = self.kinematics
        nk = self.numeric()
        st = self._initial(None)
        pv = self.param_values()
        given = {}
        coord_names = {c.name for c in kin.coordinates}
        for k, v in st.values.items():
            if k in coord_names:
                given[k] = self._value(v, pv, f"{st.path}.{k}")
        guess = {k: self._value(v, pv, f"{st.path}.guess.{k}") for k, v in st.guess.items()
                 if k in coord_names}
        for r in kin.roots:
            for ax in "xy":
                given.setdefault(f"{r}_{ax}", 0.0)
        where = f"mechanism {self.name!r}: the reference configuration" + (
            f" ({self._where(st.path)})" if st.path else "")
        if kin.loops:
            q, _ = self._assemble_q(given, guess, dict(st.assembly), nk, where)
        else:
            q = np.zeros(nk.n)
            for k, v in {**guess, **given}.items():
                q[kin.coord_index[k]] = v
        idx = kin.coord_index
        pref, forced = [], []
        for d in self.drivers:
            if d in idx:
                forced.append(idx[d])
            else:
                for c in kin.coordinates:
                    if c.body == d:
                        forced.append(idx[c.name])
        for r in kin.roots:
            pref += [idx[f"{r}_x"], idx[f"{r}_y"]]
        for tq in self.torques:
            if tq.body is not None:
                body = tq.body
            else:
                j = self.joints[self._joint_index[tq.joint]]
                b, a = j.b.split(".")[0], j.a.split(".")[0]
                rot = {x.name: x.rotates for x in self.bodies}
                body = b if rot.get(b) else a
            if f"{body}_theta" in idx:
                pref.append(idx[f"{body}_theta"])
        pref += list(range(nk.n))
        choice = choose_coordinates(nk, q, list(dict.fromkeys(pref)), grubler=self.grubler(),
                                    forced=forced,
                                    where=lambda i: self._where(self.joints[i].path),
                                    label=f"mechanism {self.name!r}")
        self._check_inertia(choice, nk, q)
        if choice.notes and choice.notes[-1].startswith("no choice stays regular"):
            warnings.warn(f"mechanism {self.name!r}: {'; '.join(choice.notes)}; the equations "
                          f"are singular where the dependent coordinates lock (see "
                          f"`coordinate_choice.notes`)", stacklevel=2)
        return choice

    def _check_inertia(self, choice, nk, q):
        """Every independent coordinate must move some mass (else M is singular)."""
        kin = self.kinematics
        idx = kin.coord_index
        ind = [idx[n] for n in choice.independent]
        dep = [idx[n] for n in choice.dependent]
        S = np.zeros((nk.n, len(ind)))
        S[ind, range(len(ind))] = 1.0
        if dep:
            J = nk.jac(q)
            S[dep] = -np.linalg.solve(J[:, dep], J[:, ind])
        pv = self.param_values()
        Mg = np.zeros((len(ind), len(ind)))
        for b in self.bodies:
            m = pv.get(f"{b.name}_m", pv.get(b.mass) if isinstance(b.mass, str) else None)
            if m is None:
                m = float(b.mass)
            _, Jc = nk.chain(b.name).eval(q, True)
            Mg += m * (Jc @ S).T @ (Jc @ S)
            if b.rotates:
                Ib = pv.get(f"{b.name}_J", pv.get(b.inertia) if isinstance(b.inertia, str) else None)
                if Ib is None:
                    Ib = float(b.inertia)
                row = S[idx[f"{b.name}_theta"]]
                Mg += Ib * np.outer(row, row)
        w, V = np.linalg.eigh(Mg)
        if w.size and w[0] <= 1e-12 * max(1.0, abs(w[-1])):
            k = int(np.argmax(np.abs(V[:, 0])))
            name = choice.independent[k]
            raise ModelError(
                f"mechanism {self.name!r}: under-constrained: the coordinate `{name}` moves no "
                f"mass (the bodies it moves are massless and have no inertia at the default "
                f"parameters), so the mass matrix is singular; give them mass or inertia, or "
                f"constrain the coordinate with a joint")

    def state_problems(self, x: dict, values: dict | None = None, tol: float = 1e-9) -> list:
        """The loops open by more than `tol` at the state `x`, one message each (none: ``[]``).

        `values` are parameter values (unknown names are ignored, so a model's
        full value dict can be passed). The shape of ``ModelSpec.state_check``.
        """
        params = self._known(values)
        res = self.loop_residuals(x, params)
        out = []
        for lp in self.kinematics.loops:
            for r in lp.rows:
                v = res[r]
                if not (abs(v) <= tol):
                    unit = "rad" if r.endswith("_angle") else "m"
                    out.append(f"loop `{lp.name}` (bodies {', '.join(lp.bodies)}) is open: "
                               f"`{r}` = {v:.3g} {unit} (tolerance {tol:g}); assemble the state "
                               f"(give the independent coordinates "
                               f"{', '.join(self.coordinate_choice.independent)} and let the "
                               f"loops place the others)")
        return out

    def complete_state(self, x: dict, values: dict | None = None, given=()) -> dict:
        """`x` with its coordinates solved so that every loop closes (``ModelSpec.assemble``).

        The coordinates in `given` are held; so are the other independent
        coordinates, as long as the loops leave room (a given dependent
        coordinate frees an independent one, the last first). The others are
        solved by Newton from their values in `x`, on the same branch (the
        assembly modes found at `x` are kept where `x` is closed). Rates of the
        held coordinates are taken from `x` (given ones as they are), the
        others follow from ``J qdot = 0``; the other states are left as they are.
        """
        params = self._known(values)
        kin = self.kinematics
        nk = self.numeric(params)
        coords = [c.name for c in kin.coordinates]
        missing = [c for c in coords if c not in x]
        if missing:
            raise ModelError(f"mechanism {self.name!r}: the state lacks the coordinates {missing}")
        given = set(given)
        held = [c for c in coords if c in given]
        dof = self.coordinate_choice.dof
        for c in self.coordinate_choice.independent:
            if c not in held and len(held) < dof:
                held.append(c)
        q0 = np.array([float(x[c]) for c in coords])
        modes = {}
        if max((abs(v) for v in nk.phi(q0)), default=0.0) < 1e-6 * nk.length_scale:
            for lp in kin.loops:
                for i, _ in lp.cycle:
                    if i is not None and i >= 0 and self.joints[i].kind.has_angle:
                        try:
                            sgn = nk.elbow(i, q0)
                        except ModelError:
                            continue
                        modes.setdefault(self.joint_names[i],
                                         "elbow-up" if sgn > 0 else "elbow-down")
        values_in = {c: float(x[c]) for c in held}
        for c in kin.coordinates:
            if c.name in held and c.rate in x:
                values_in[c.rate] = float(x[c.rate])
        guess = {c: float(x[c]) for c in coords if c not in held}
        a = self.assemble(values_in, params=params, assembly=modes, guess=guess)
        out = dict(x)
        out.update({k: v for k, v in a.coordinates.items()})
        out.update({k: v for k, v in a.rates.items() if k in x})
        return out
