"""A sweep's runs as one parameter matrix and one matrix of initial states.

Each run of ``bondleg sweep`` has the values ``bondleg simulate`` would give it
(:meth:`bondleg.runtime.Model.prepare`: parameter set < phase < zeroed
elements < ``--set`` < the run's own values, bounds and relations, the phase's
``prepare`` hook, the initial state and its ``--x0`` values). Preparing every
run that way costs about a millisecond of Python per run; here the runs of one
subset are prepared together:

1. one run (the first) is prepared exactly as ``bondleg simulate`` does;
2. the steps that could depend on the varied values are looked at once: a
   derived default that depends on a varied parameter, the model's relations,
   the phase's hook, an initial state assembled from the parameter values, the
   state check, and an assembly around varied initial values. Each is called
   on the first run's values with a dictionary that records which names it
   reads; one that reads a varied name (or all names) makes the runs go one by one;
3. otherwise the varied columns are written into copies of the first run's
   vectors, and the bounds of the varied parameters are compared as arrays;
   a run outside them is prepared on its own, for its exact message.

Both ways give the same numbers (tests/bondleg/commands/test_sweep_rows.py compares them).
"""

from __future__ import annotations

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["prepare_rows", "prepare_one_by_one"]


class _Reads(dict):
    """A dict that records the keys read from it (``everything`` once it is iterated)."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.read: set = set()
        self.everything = False

    def __getitem__(self, k):
        self.read.add(k)
        return super().__getitem__(k)

    def get(self, k, default=None):
        self.read.add(k)
        return super().get(k, default)

    def __contains__(self, k):  # whether a varied name is set is the same for every run
        return super().__contains__(k)

    def _all(self):
        self.everything = True

    def __iter__(self):
        self._all()
        return super().__iter__()

    def keys(self):
        self._all()
        return super().keys()

    def values(self):
        self._all()
        return super().values()

    def items(self):
        self._all()
        return super().items()

    def copy(self):
        self._all()
        return dict(super().items())

    def __len__(self):
        self._all()
        return super().__len__()

    def touches(self, names) -> bool:
        return self.everything or bool(self.read & set(names))


class _OneByOne(Exception):
    """The runs of this group must be prepared one by one."""


def _one(model, task, over, x0, zero):
    return model.prepare(task.phase, task.pset_obj, zero=zero, overrides=over, x0=x0,
                         t_end=task.t_end, dt=task.dt, rtol=task.rtol, atol=task.atol,
                         outputs="all", options=task.options, initial=task.initial)


def _row(task, rows, i):
    over = dict(task.sets)
    x0 = dict(task.x0)
    for name, v in zip(task.varied, rows[i]):
        if name.startswith("x0."):
            x0[name[3:]] = float(v)
        else:
            over[name] = float(v)
    return over, x0


def prepare_one_by_one(model, task, rows, zero, idx, P, X0, invalid, groups) -> None:
    """Prepare the runs `idx` (rows of the design `rows`) each on its own."""
    for i in idx:
        over, x0 = _row(task, rows, i)
        try:
            r = _one(model, task, over, x0, zero)
        except ModelError as err:
            invalid[i] = " ".join(str(err).split())
            continue
        P[i] = r["p"]
        X0[i] = r["x0"]
        _group(groups, r).append(i)


def _group(groups, r):
    """The runs sharing one input table, time grid and event settings."""
    u = r["u"]
    key = None if u is None else (np.ascontiguousarray(u[0]).tobytes(),
                                  np.ascontiguousarray(u[1]).tobytes())
    g = groups.get(key)
    if g is None:
        g = groups[key] = {"u": u, "t_eval": r["t_eval"], "events": r["events"], "rows": []}
    return g["rows"]


def _derived_closure(cm, names, given) -> set:
    """`names` and every derived default (not given) that depends on one of them."""
    exprs = cm.spec.get("param_default_exprs", {})
    out = set(names)
    changed = True
    while changed:
        changed = False
        for name, e in exprs.items():
            if name in out or name in given:
                continue
            if any(cm.param_names[d] in out for d in e["deps"]):
                out.add(name)
                changed = True
    return out


def _check_fast(model, task, zero, over0, x00, first) -> tuple:
    """Raise _OneByOne unless the varied values enter only as columns; else ``(hook_set,)``:
    the varied parameters whose value the phase's hook sets itself."""
    spec, cm = model.spec, model.compiled()
    pnames = [k for k in task.varied if not k.startswith("x0.")]
    snames = [k[3:] for k in task.varied if k.startswith("x0.")]
    ph = spec.phase(task.phase)
    values0 = model.values(ph.name, task.pset_obj, zero=zero, overrides=over0)
    dep = _derived_closure(cm, pnames, values0)
    if dep - set(pnames):
        raise _OneByOne
    full0 = dict(zip(cm.param_names, cm.params(**values0)))
    if spec.relations is not None and pnames:
        rec = _Reads(full0)
        spec.relations(rec)
        if rec.touches(pnames):
            raise _OneByOne
    hook_set = set()
    if ph.prepare is not None:
        vals, ovr = _Reads(values0), _Reads(over0)
        ctx = {"model": model, "phase": ph.name, "values": vals, "zero": zero,
               "parameter_set": first["parameter_set"], "overrides": ovr, "rtol": first["rtol"],
               "atol": first["atol"], "options": _phase_options(ph, task.options)}
        out, _ = ph.prepare(ctx)
        if vals.touches(pnames) or ovr.touches(pnames):
            raise _OneByOne
        hook_set = {k for k in pnames if k in out and out[k] != values0.get(k)}
    pset = first["parameter_set"]
    name = task.initial or ph.x0
    base = pset.initial_states.get(name)
    if callable(base):
        rec = _Reads(full0)
        base(rec)
        if rec.touches(pnames):
            raise _OneByOne
    if spec.assemble is not None and (snames or (task.x0 and pnames)):
        raise _OneByOne  # a closed chain is assembled around the values given
    if spec.state_check is not None and (pnames or snames):
        st, fl = _Reads(dict(zip(cm.state_names, x00))), _Reads(full0)
        spec.state_check(st, fl)
        if st.touches(snames) or fl.touches(pnames):
            raise _OneByOne
    return hook_set


def _phase_options(ph, options) -> dict:
    declared = dict(getattr(ph, "options", {}) or {})
    out = {k: v[0] for k, v in declared.items()}
    out.update(options or {})
    return out


def prepare_rows(model, task, rows, zero, idx, P, X0, invalid, groups) -> None:
    """Prepare the runs `idx` (rows of the design `rows`, one subset `zero`) together.

    Writes their parameter vectors into ``P[idx]``, their initial states into
    ``X0[idx]``, the reason of each invalid run into ``invalid`` (run -> message)
    and each valid run's index into the list of its group in ``groups`` (runs
    sharing an input table and time grid).
    """
    idx = np.asarray(idx, dtype=np.int64)
    if idx.size == 0:
        return
    i0 = int(idx[0])
    over0, x00 = _row(task, rows, i0)
    try:
        first = _one(model, task, over0, x00, zero)
    except ModelError:
        prepare_one_by_one(model, task, rows, zero, idx, P, X0, invalid, groups)
        return
    if idx.size == 1:
        P[i0], X0[i0] = first["p"], first["x0"]
        _group(groups, first).append(i0)
        return
    try:
        hook_set = _check_fast(model, task, zero, over0, first["x0"], first)
    except _OneByOne:
        prepare_one_by_one(model, task, rows, zero, idx, P, X0, invalid, groups)
        return
    cm = model.compiled()
    spec = model.spec
    V = np.asarray(rows[idx], dtype=np.float64)
    Pg = np.repeat(first["p"][None, :], idx.size, axis=0)
    Xg = np.repeat(first["x0"][None, :], idx.size, axis=0)
    suspect = np.zeros(idx.size, dtype=bool)
    for j, name in enumerate(task.varied):
        if name.startswith("x0."):
            Xg[:, cm.state_index[name[3:]]] = V[:, j]
            continue
        if name in hook_set:
            continue
        Pg[:, cm.param_index[name]] = V[:, j]
        b = spec.bounds.get(name)
        if b is not None:
            v = V[:, j]
            bad = ~np.isfinite(v)
            if b.low is not None:
                bad |= (v <= b.low) if b.strict_low else (v < b.low)
            if b.high is not None:
                bad |= (v >= b.high) if b.strict_high else (v > b.high)
            suspect |= bad
    good = ~suspect
    P[idx[good]] = Pg[good]
    X0[idx[good]] = Xg[good]
    _group(groups, first).extend(int(i) for i in idx[good])
    if suspect.any():  # each on its own: its exact message (or, rarely, valid after all)
        prepare_one_by_one(model, task, rows, zero, idx[suspect], P, X0, invalid, groups)
