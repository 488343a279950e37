"""The self-contained ``report.html`` of a study: plain sentences, tables and figures inline."""

from __future__ import annotations

import base64
import html
import math

import pandas as pd

from .analysis import ALPHA, CRITICAL_H
from .tables import TITLE, cell


def reading(obj: dict, subj: dict) -> list[str]:
    """Plain sentences for each test, as the paper reads them (H ≥ 9.21 rejects; α = 0.01)."""
    out = []

    def one(name: str, r: dict) -> str:
        kw, mw = r["kruskal"], r["mannwhitney"]
        if kw["reject"] is None:
            s = f"{name}: Kruskal–Wallis not computed ({kw.get('reason', 'too few values')})"
        else:
            verdict = "the algorithms differ (H0 rejected)" if kw["reject"] else "no difference shown (H0 kept)"
            s = f"{name}: H = {kw['H']:.2f} {'≥' if kw['reject'] else '<'} {CRITICAL_H:.2f}, {verdict}"
        if mw["p"] is not None and not math.isnan(mw["p"]):
            diff = "differ" if mw["p"] < ALPHA else "do not differ significantly"
            s += f"; IAMPDM vs RBDM p = {cell(mw['p'])}: they {diff} (α = {ALPHA})"
        return s + "."

    for sc, ms in obj.items():
        out += [one(f"{TITLE[sc]} {m}", r) for m, r in ms.items()]
    out.append(one("Q2", subj["q2"]))
    return out


def page(ctx: dict) -> str:
    """The report as one HTML document; ``ctx`` is the summary plus people and sections
    (heading, table, figures[, explanation — a sentence, or a mapping of column → meaning])."""
    esc = html.escape
    parts = [
        f"<h1>Results of study {esc(str(ctx['study']))}</h1>",
        f"<p>Data directory <code>{esc(ctx['data_dir'])}</code>, {ctx['participants']} participants, "
        f"{ctx['excluded']} excluded from the subjective analysis. Generated {esc(ctx['generated'])}.</p>",
    ]
    exc = [p for p in ctx["people"] if p["excluded"]]
    parts.append(
        "<p>Excluded (subjective analysis only): "
        + (", ".join(f"<b>{esc(p['id'])}</b> ({esc(str(p['reason']))})" for p in exc) or "none")
        + "</p>"
    )
    parts.append(
        f"<p>Outliers removed by the IQR rule per group; Kruskal–Wallis rejects H0 when "
        f"H ≥ {CRITICAL_H:.2f} (χ², df = 2, α = {ALPHA}); Mann–Whitney compares IAMPDM with RBDM. "
        f"Objective data: {esc(_scenarios(ctx['objective']['scenarios']))}, one value per completed trial. "
        + " ".join(esc(s) for s in ctx["absent"])
        + "</p>"
    )
    parts.append(
        "<h2>Reading of the statistics</h2><ul>" + "".join(f"<li>{esc(s)}</li>" for s in ctx["reading"]) + "</ul>"
    )
    if ctx["warnings"]:
        parts.append("<h2>Warnings</h2><ul>" + "".join(f"<li>{esc(w)}</li>" for w in ctx["warnings"]) + "</ul>")
    for heading, df, figs, *note in ctx["sections"]:
        parts.append(f"<h2>{esc(heading)}</h2>")
        for n in note:
            if isinstance(n, dict):
                parts.append("<dl>" + "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in n.items()) + "</dl>")
            else:
                parts.append(f"<p>{esc(n)}</p>")
        parts.append(df.map(cell).to_html(index=False, border=1))
        if figs:
            parts.append(
                "<div class='figs'>"
                + "".join(
                    f'<img alt="{esc(name)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'
                    for name, png in figs
                )
                + "</div>"
            )
    parts.append(
        "<h2>Participants</h2>"
        + pd.DataFrame(ctx["people"]).drop(columns=["sha256"]).to_html(index=False, na_rep="", border=1)
    )
    style = (
        "body{font-family:sans-serif;max-width:70em;margin:1em auto}table{border-collapse:collapse;"
        "margin:.5em 0}td,th{padding:2px 8px;text-align:right}.figs{display:flex;flex-wrap:wrap;gap:4px}"
        ".figs img{width:min(100%,370px)}dt{font-weight:bold;float:left;clear:left;width:13em}dd{margin-left:14em}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Study report</title><style>{style}</style>"
        f"</head><body>{''.join(parts)}</body></html>\n"
    )


def _scenarios(names) -> str:
    titles = [TITLE[s] for s in names]
    if not titles:
        return "no scenario"
    return "scenario " + titles[0] if len(titles) == 1 else "scenarios " + " and ".join(titles)
