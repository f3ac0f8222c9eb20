"""Rich display in notebooks: models show their equations, parameters, states and bond graph;
runs a summary and a small plot.

``Model._repr_html_`` / ``_repr_latex_`` and ``Run._repr_html_`` call these. Every
figure is inline (SVG or a base64 PNG), so a saved notebook shows them anywhere.
"""

from __future__ import annotations

import base64
import io
from html import escape

__all__ = ["model_html", "model_latex", "run_html", "figure_png", "figure_svg"]

#: largest model (in states) whose equations are written out in the display
MAX_STATES_SHOWN = 8
#: largest total length of the equations' LaTeX shown
MAX_LATEX = 6000


def figure_png(fig, dpi: float = 80) -> str:
    """A matplotlib figure as a ``data:image/png;base64`` URI."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def figure_svg(fig) -> str:
    """A matplotlib figure as inline SVG text (without the XML header)."""
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "bondleg"}):  # the same ids on every run
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue()
    return text[text.find("<svg"):]


def _equations_latex(model):
    """LaTeX of ``M xdot = F`` per row, or None when the model is too large to show."""
    import sympy as sp

    s = model.system()
    if len(s.states) > MAX_STATES_SHOWN:
        return None
    rows = []
    for i in range(len(s.states)):
        lhs = sp.Add(*[s.M[i, j] * s.rates[j] for j in range(len(s.states)) if s.M[i, j] != 0])
        rows.append(f"{sp.latex(lhs)} &= {sp.latex(s.F[i])}")
    text = r"\begin{aligned}" + r" \\ ".join(rows) + r"\end{aligned}"
    return text if len(text) <= MAX_LATEX else None


def model_latex(model) -> str:
    """The equations ``M xdot = F`` as LaTeX (display math), or a note for large models."""
    text = _equations_latex(model)
    if text is None:
        n = len(model.system().states)
        return (rf"$\text{{{model.name}: {n} states; the equations are too large to show "
                rf"(bondleg equations --model ... --format latex)}}$")
    return f"$${text}$$"


def _table(rows, head) -> str:
    h = "".join(f"<th style='text-align:left'>{escape(str(c))}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td style='text-align:left'>{escape(str(c))}</td>"
                                    for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def model_html(model) -> str:
    """An HTML summary of a model: description, states, parameters, equations, bond graph."""
    spec = model.spec
    s = model.system()
    parts = [f"<h4>{escape(model.name)}: {escape(spec.description)}</h4>",
             f"<p>phases: {escape(', '.join(spec.phases))}; parameter sets: "
             f"{escape(', '.join(spec.parameter_sets))}</p>"]
    parts.append("<details open><summary>states</summary>" + _table(
        [(si.name, si.kind, si.element) for si in s.state_info], ("state", "kind", "element"))
        + "</details>")
    units = dict(getattr(s, "param_units", {}) or {})
    parts.append("<details><summary>parameters</summary>" + _table(
        [(p.name, f"{s.param_defaults.get(p.name, float('nan')):.6g}", units.get(p.name, ""))
         for p in s.params], ("parameter", "default", "unit")) + "</details>")
    eq = _equations_latex(model)
    if eq is not None:
        parts.append(f"<details open><summary>equations M xdot = F</summary>$${eq}$$</details>")
    else:
        parts.append(f"<p>{len(s.states)} states: the equations are too large to show here "
                     "(<code>bondleg equations --model ... --format latex</code>).</p>")
    try:
        from .draw import draw_bond_graph

        svg = figure_svg(draw_bond_graph(model.graph()))
        parts.append("<details><summary>bond graph</summary>"
                     f"<div style='max-width:100%;overflow:auto'>{svg}</div></details>")
    except Exception as err:  # noqa: BLE001 - an equations-only model has no graph to draw
        parts.append(f"<p>(no bond graph: {escape(str(err).splitlines()[0])})</p>")
    return "<div>" + "".join(parts) + "</div>"


def run_html(run) -> str:
    """An HTML summary of a run: status, time, events, and a small plot."""
    ev = "; ".join(f"{k} at {', '.join(f'{t:.6g}' for t in v[:3])} s"
                   for k, v in run.t_events.items()) or "none"
    rows = [("model", run.model), ("phase", run.phase), ("parameters", run.parameter_set),
            ("status", f"{run.status}: {run.message}"), ("t_end", f"{run.t_end:.6g} s"),
            ("rows", len(run.t)), ("events", ev),
            ("steps", f"{run.n_steps} ({run.n_rhs} rhs evaluations, {run.method})")]
    html = _table(rows, ("", ""))
    try:
        from matplotlib.figure import Figure

        from .plots import guess_unit

        fig = Figure(figsize=(6.0, 2.6))
        ax = fig.subplots()
        cols = list(run.state_names[: min(4, len(run.state_names))])
        import numpy as np

        for c in cols:
            y = run.column(c)
            if guess_unit(c, {}) in ("rad", "rad/s"):
                y = np.degrees(y)
            ax.plot(run.t, y, label=c)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize="small")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        html += f"<img alt='run plot' src='{figure_png(fig)}'/>"
    except Exception as err:  # noqa: BLE001 - a summary without its plot is still a summary
        html += f"<p>(no plot: {escape(str(err))})</p>"
    return "<div>" + html + "</div>"
