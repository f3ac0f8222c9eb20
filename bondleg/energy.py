"""Energy outputs of every model with a bond graph, their balance along a run, and its figure.

:func:`with_energy` adds the outputs of :func:`bondgraph.energy.energy_outputs`
to a model's derived system (the model's :attr:`~bondgraph.model.ModelSpec.energy`
says which sources are potentials: gravity, springs written as forces). A run
asks for them with ``outputs="energy"`` (``bondleg simulate --energy``);
:func:`balance` measures how well ``energy_rate = power_in - power_dissipated``
closes, and :func:`energy_figure` draws it (``--plot-energy``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bondgraph import DerivedSystem
from bondgraph.energy import ENERGY_NAMES, EnergyUnavailable, energy_outputs, parse_roles
from bondgraph.errors import ModelError

__all__ = ["with_energy", "energy_names", "require_energy", "balance", "energy_figure"]


def _roles(spec):
    roles = spec.energy
    return roles() if callable(roles) else roles


def with_energy(system, graph, spec):
    """The system with its energy outputs appended (unchanged when it has no graph).

    A graph whose energy cannot be written (a nonlinear law without a closed
    integral) keeps its other outputs; :func:`require_energy` then says why.
    """
    if graph is None:
        return system
    try:
        extra = energy_outputs(graph.freeze(), system, parse_roles(_roles(spec), system, spec.name))
    except EnergyUnavailable:
        return system
    clash = [k for k in extra if k in system.outputs]
    names = {s.name for s in (*system.states, *system.params, *system.inputs)}
    clash += [k for k in extra if k in names]
    if clash:
        raise ModelError(f"model {spec.name!r}: the energy output name(s) {', '.join(clash)} are "
                         "already a state, parameter or output of the model; rename those")
    merged = dict(system.outputs)
    merged.update(extra)
    return replace(system, outputs=merged)


def energy_names(output_names) -> tuple:
    """The energy and power outputs among `output_names`, totals first."""
    have = [k for k in ENERGY_NAMES if k in output_names]
    if not have:
        return ()
    rest = [k for k in output_names if k.startswith(("power_in_", "power_dissipated_"))]
    return tuple(have + rest)


def require_energy(model) -> None:
    """Raise a ModelError saying why `model` has no energy outputs (nothing when it has)."""
    cm = model.compiled()
    if energy_names(cm.output_names):
        return
    made = model.spec.build()
    if isinstance(made, DerivedSystem):
        raise ModelError(f"model {model.name!r} is given as equations ({model.spec.source}), not "
                         "as a bond graph: it has no elements to write its energy from")
    system = model.system()
    try:
        energy_outputs(model.graph().freeze(), system,
                       parse_roles(_roles(model.spec), system, model.name))
    except EnergyUnavailable as err:
        raise ModelError(f"model {model.name!r} has no energy outputs: {err}") from None
    raise ModelError(f"model {model.name!r} has no energy outputs (its kernels were compiled "
                     "without them); clear the kernel cache and run again")


def balance(run) -> dict:
    """How well a run's energy balance closes.

    Returns
    -------
    dict
        ``rate`` (the stored energy's rate, W), ``net`` (power in minus power
        dissipated, W), ``residual`` (their difference, shape (n,)), ``worst``
        (its largest magnitude), ``peak`` (the largest of |rate|, |power in|,
        |power dissipated| and |d energy_kinetic / dt|, the power a conservative model
        trades between its stores), ``relative`` (worst / peak), ``drift`` (largest
        ``|E(t) - E(t0) - int net dt|`` within each phase, J, by the trapezoid
        rule on the output grid) and ``energy_scale`` (largest |energy_total|).
    """
    try:
        rate = run.column("energy_rate")
        p_in = run.column("power_in")
        p_out = run.column("power_dissipated")
        total = run.column("energy_total")
    except ModelError:
        raise ModelError(f"run of {run.model!r} has no energy outputs: simulate it with "
                         "outputs='energy' (bondleg simulate --energy)") from None
    net = p_in - p_out
    res = rate - net
    kin = run.column("energy_kinetic")
    flow = np.zeros_like(kin)  # the kinetic energy's rate: the power a conservative model trades
    for k in np.unique(run.segment):
        i = np.flatnonzero(run.segment == k)
        if len(i) > 2:
            flow[i] = np.gradient(kin[i], run.t[i])
    peak = float(max(np.max(np.abs(rate), initial=0.0), np.max(np.abs(p_in), initial=0.0),
                     np.max(np.abs(p_out), initial=0.0), np.max(np.abs(flow), initial=0.0)))
    worst = float(np.max(np.abs(res), initial=0.0))
    drift = 0.0
    for k in np.unique(run.segment):
        i = np.flatnonzero(run.segment == k)
        if len(i) < 2:
            continue
        t = run.t[i]
        work = np.concatenate([[0.0], np.cumsum(0.5 * (net[i][1:] + net[i][:-1]) * np.diff(t))])
        drift = max(drift, float(np.max(np.abs(total[i] - total[i][0] - work))))
    return {"rate": rate, "net": net, "residual": res, "worst": worst, "peak": peak,
            "relative": worst / peak if peak > 0 else 0.0, "drift": drift,
            "energy_scale": float(np.max(np.abs(total), initial=0.0))}


def energy_figure(run, title: str | None = None):
    """The energy balance of a run: the energies, rate against net power, and the residual."""
    from matplotlib.figure import Figure

    b = balance(run)
    fig = Figure(figsize=(14, 3.9))
    ax = fig.subplots(1, 3)
    t = run.t
    for name, label in (("energy_kinetic", "kinetic"), ("energy_potential", "potential"),
                        ("energy_total", "total")):
        ax[0].plot(t, run.column(name), label=label)
    net = b["net"]
    tot = run.column("energy_total")
    work = np.zeros_like(tot)
    for k in np.unique(run.segment):
        i = np.flatnonzero(run.segment == k)
        if len(i):
            w = np.concatenate([[0.0], np.cumsum(0.5 * (net[i][1:] + net[i][:-1]) * np.diff(t[i]))])
            work[i] = tot[i][0] + w
    ax[0].plot(t, work, "k:", lw=1.2, label="E(t0) + int (P_in - P_diss) dt")
    ax[0].set(xlabel="time (s)", ylabel="energy (J)", title="stored energy")
    ax[1].plot(t, b["rate"], lw=2.2, alpha=0.6, label="dE/dt (power into storage)")
    ax[1].plot(t, net, "k--", lw=1.0, label="P_in - P_dissipated")
    ax[1].set(xlabel="time (s)", ylabel="power (W)", title="balance")
    res = np.abs(b["residual"])
    floor = max(b["peak"], 1e-300) * 1e-18
    ax[2].semilogy(t, np.maximum(res, floor), color="C3")
    ax[2].set(xlabel="time (s)", ylabel="|dE/dt - (P_in - P_diss)| (W)",
              title=f"residual: worst {b['worst']:.2e} W\n= {b['relative']:.1e} of the peak "
                    f"power {b['peak']:.3g} W")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize="small")
    ax[1].legend(fontsize="small")
    fig.suptitle(title or f"{run.model}: energy balance ({run.phase}, parameters "
                 f"{run.parameter_set})")
    fig.tight_layout()
    return fig
