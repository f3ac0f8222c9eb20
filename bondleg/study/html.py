"""The study as one web page: ``bondleg study --html`` writes ``report.html``.

One self-contained file: Table 4 and the rankings summary, the claims with the
numbers behind them (a table with one row per claim), every figure inline (PNG
as ``data:`` URIs), the equivalent mechanisms and the reduced graphs. Nothing is
loaded from elsewhere, so the file can be mailed or opened offline; no script
runs in it.
"""

from __future__ import annotations

import base64
import re
from html import escape
from pathlib import Path

from .report import equivalents_md, method_finding, table4_md
from .setup import atomic_write

__all__ = ["write_html", "markdown_html"]

_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:24px auto;padding:0 16px;
color:#222;line-height:1.45}table{border-collapse:collapse;margin:10px 0}th,td{border:1px solid
#ccc;padding:4px 8px;text-align:left;vertical-align:top}th{background:#f2f2f2}
figure{margin:18px 0}figure img{max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:0.9em;color:#555}.holds{color:#1a7f37;font-weight:bold}
.fails{color:#b42318;font-weight:bold}.na{color:#777}code{background:#f5f5f5;padding:0 3px}
nav a{margin-right:14px}"""


def _inline(text: str) -> str:
    """Escape, then **bold** and `code` of one line of markdown."""
    t = escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def markdown_html(md: str, *, shift: int = 1) -> str:
    """The few markdown forms the study writes (headings, tables, lists, paragraphs) as HTML."""
    out, para, rows, items = [], [], [], []

    def flush():
        if para:
            out.append(f"<p>{_inline(' '.join(para))}</p>")
            para.clear()
        if rows:
            head, body = rows[0], [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head)
                       + "</tr></thead><tbody>" + "".join(
                           "<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>"
                           for r in body) + "</tbody></table>")
            rows.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in items) + "</ul>")
            items.clear()

    for line in md.splitlines():
        s = line.strip()
        if not s:
            flush()
        elif s.startswith("#"):
            flush()
            level = min(len(s) - len(s.lstrip("#")) + shift, 6)
            out.append(f"<h{level}>{_inline(s.lstrip('#').strip())}</h{level}>")
        elif s.startswith("|"):
            if para or items:
                flush()
            rows.append([c.strip() for c in s.strip("|").split("|")])
        elif s.startswith("- "):
            if para or rows:
                flush()
            items.append(s[2:])
        else:
            if rows or items:
                flush()
            para.append(s)
    flush()
    return "\n".join(out)


_CAPTIONS = {
    "fig4_step.png": "One step: swing until touchdown, stance until lift-off (cf. the paper's Fig. 4).",
    "fig5_swing_levels.png": "Swing: the best zeroed subset of each level (cf. Fig. 5).",
    "fig6_stance_levels.png": "Stance: the best zeroed subset of each level (cf. Fig. 6).",
    "fig7_swing_level5_graph.png": "Swing, level 5: the bond graph with the reduced bonds grey (cf. Fig. 7).",
    "fig8_swing_level4_graph.png": "Swing, level 4: the reduced bond graph (cf. Fig. 8).",
    "fig9_stance_level6_graph.png": "Stance, level 6: the reduced bond graph (cf. Fig. 9).",
    "fig10_double_pendulum.png": "The level-4 leg and its double pendulum (cf. Fig. 10).",
    "fig11_slip.png": "The level-6 leg and the SLIP (cf. Fig. 11).",
}


def _claims_table(claims) -> str:
    rows = []
    for c in claims:
        cls, word = {True: ("holds", "holds"), False: ("fails", "does not hold"),
                     None: ("na", "not evaluated")}[c["holds"]]
        rows.append(f"<tr><td>{c['id']}</td><td>{_inline(c['claim'])}</td>"
                    f"<td class='{cls}'>{word}</td><td>{_inline(c['evidence'])}</td>"
                    f"<td>{_inline(c.get('sensitivity', ''))}</td></tr>")
    return ("<table id='claims'><thead><tr><th>#</th><th>claim</th><th>verdict</th>"
            "<th>the numbers</th><th>sensitivity</th></tr></thead><tbody>" + "".join(rows)
            + "</tbody></table>")


def write_html(s: dict, out: Path, cfg, case_labels) -> Path:
    """Write ``report.html`` into `out` from the study summary `s`; returns its path."""
    out = Path(out)
    figures = []
    for name in s.get("figures", []):
        path = out / name
        if not path.is_file():
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        cap = _CAPTIONS.get(name, name)
        figures.append(f"<figure id='{escape(name)}'><img alt='{escape(cap)}' "
                       f"src='data:image/png;base64,{data}'><figcaption>{escape(name)}: "
                       f"{escape(cap)}</figcaption></figure>")
    holds = sum(1 for c in s["claims"] if c["holds"] is True)
    fails = sum(1 for c in s["claims"] if c["holds"] is False)
    t = s.get("timings", {})
    finding = method_finding(s.get("reduced", {}))
    body = [
        "<h1>The Linkage Leg study: Ragusila &amp; Emami (2014), reproduced</h1>",
        "<nav><a href='#table4'>Table 4</a><a href='#claims-h'>Claims</a>"
        "<a href='#figures'>Figures</a><a href='#equivalents'>Equivalents</a></nav>",
        f"<p>Cases {escape(', '.join(case_labels))}; phases {escape(', '.join(cfg.phases))}. "
        f"{holds} claims hold, {fails} do not, {len(s['claims']) - holds - fails} not evaluated. "
        f"Step 1: {t.get('step1_simulations', 'n/a')} simulations. The leg's lost numbers are a "
        "reconstruction (docs/reconstruction.md), not tuned to make any claim pass.</p>",
        "<section id='table4'>", markdown_html(table4_md(s["table4"], case_labels)), "</section>",
        "<section><h2 id='claims-h'>The paper's claims, with their numbers</h2>",
        _claims_table(s["claims"]),
        (f"<h3>A finding about the method</h3>{markdown_html(finding)}" if finding else ""),
        "</section>",
        "<section id='figures'><h2>Figures</h2>", *figures, "</section>",
        "<section id='equivalents'>",
        markdown_html(equivalents_md(s["equivalents"], s.get("reduced", {}), s.get("focus", ""))),
        "</section>",
    ]
    page = ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            "<title>bondleg study report</title><link rel='icon' href='data:,'>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
    path = out / "report.html"
    atomic_write(path, page)
    return path
