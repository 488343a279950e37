"""The paper's tables from the results of ``analysis.compare``: DataFrames at full precision
(for CSV), and their Markdown and LaTeX forms, rounded as the paper prints them."""

from __future__ import annotations

import math

import pandas as pd

from .analysis import ALGORITHMS, METRICS

ORDER = ("nia", "rbdm", "iampdm")  # the paper's row order
LABEL = {a: a.upper() for a in ALGORITHMS}


class Titles(dict[str, str]):
    """A scenario's title: the paper's name, else its protocol name in words (``slow_far``: Slow far)."""

    def __missing__(self, name: str) -> str:
        return name.replace("_", " ").capitalize()


TITLE = Titles({"delayed_crossing": "Delayed Crossing", "delayed_remaining": "Delayed Remaining"})
UNIT = {"T_end": "s", "TTC_avg": "s", "DST_avg": "m/s²"}
TEX_HEAD = {
    "T_end": r"$T_{\mathrm{end}}$ in $s$",
    "TTC_avg": r"$TTC_{\mathrm{avg}}$ in $s$",
    "DST_avg": r"$DST_{\mathrm{avg}}$ in $\frac{m}{s^2}$",
}
MU_SD = (("μ", "mean"), ("σ", "std"))


def scenario_table(res: dict) -> pd.DataFrame:
    """The paper's res_table form: rows μ/σ per algorithm, columns the three metrics."""
    rows = []
    for alg in ORDER:
        rows.append({"row": f"μ {LABEL[alg]}", **{m: res[m]["groups"][alg]["mean"] for m in METRICS}})
        rows.append({"row": f"σ {LABEL[alg]}", **{m: res[m]["groups"][alg]["std"] for m in METRICS}})
    return pd.DataFrame(rows)


def kruskal_table(obj: dict) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "scenario": sc,
                "metric": m,
                "H": r["kruskal"]["H"],
                "p": r["kruskal"]["p"],
                "df": r["kruskal"]["df"],
                "critical": r["kruskal"]["critical"],
                "reject": r["kruskal"]["reject"],
                **{f"n_{LABEL[a]}": r["groups"][a]["n"] for a in ORDER},
            }
            for sc, ms in obj.items()
            for m, r in ms.items()
        ]
    )


def mannwhitney_table(obj: dict) -> pd.DataFrame:
    """The paper's p_mpc_rb table: Mann–Whitney IAMPDM vs RBDM per scenario × metric."""
    return pd.DataFrame(
        [
            {"scenario": sc, "metric": m, "U": r["mannwhitney"]["U"], "p": r["mannwhitney"]["p"]}
            for sc, ms in obj.items()
            for m, r in ms.items()
        ]
    )


def q1_table(subj: dict) -> pd.DataFrame:
    return pd.DataFrame([{"algorithm": LABEL[a], "preferences": subj["q1"]["counts"][a]} for a in ORDER])


def score_table(res: dict) -> pd.DataFrame:
    """The paper's Q2 table (rows μ/σ per algorithm, here with n), then the tests' H and p."""
    g, kw, mw = res["groups"], res["kruskal"], res["mannwhitney"]
    rows = [(f"{s} {LABEL[a]}", g[a][k]) for a in ORDER for s, k in (*MU_SD, ("n", "n"))]
    rows += [
        ("H (Kruskal–Wallis)", kw["H"]),
        ("p (Kruskal–Wallis)", kw["p"]),
        ("reject H0", kw["reject"]),
        ("U (Mann–Whitney IAMPDM vs RBDM)", mw["U"]),
        ("p (Mann–Whitney IAMPDM vs RBDM)", mw["p"]),
    ]
    return pd.DataFrame(rows, columns=["row", "score"], dtype=object)  # object: n stays an int


def intermediate_table(inter: dict) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "questionnaire": q,
                "item": item,
                **{f"{s} {LABEL[a]}": r["groups"][a][k] for a in ORDER for s, k in MU_SD},
                "H": r["kruskal"]["H"],
                "p": r["kruskal"]["p"],
                "reject": r["kruskal"]["reject"],
                "MW p": r["mannwhitney"]["p"],
            }
            for q, items in inter.items()
            for item, r in items.items()
        ]
    )


def cell(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 0.01 and v != 0 else f"{v:.2f}"
    return str(v)


def markdown(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def latex(df: pd.DataFrame, scenario: str) -> str:
    """The tabular of the paper's res_table_v2crossing.tex / res_table_v2not_crossing.tex."""
    lines = [
        r"\begin{tabular}{|c|c|c|c|}",
        r"\hline",
        " & " + " & ".join(TEX_HEAD[m] for m in METRICS) + r" \\",
        r"\hline",
        r"\hline",
    ]
    for row in df.itertuples(index=False):
        sym, alg = str(row.row).split(" ")  # "μ IAMPDM": the cell is text; pandas types it as any scalar
        name = r"\mu" if sym == "μ" else r"\sigma"
        lines.append(
            f"${name}_{{\\mathrm{{{alg}}}}}$ & "
            + " & ".join("--" if math.isnan(getattr(row, m)) else f"{getattr(row, m):.2f}" for m in METRICS)
            + r" \\"
        )
        if sym == "σ":
            lines += [r"\hline", r"\hline"]
    lines.append(r"\end{tabular}")
    return (
        f"% Mean values and standard deviations of the objective metrics, {TITLE[scenario]}\n" + "\n".join(lines) + "\n"
    )
