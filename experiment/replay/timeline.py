"""A trial at a glance: the vehicle's distance, speed and acceleration, the pedestrian's distance
against the zones, the intention I and I*, and the decision in force, on one time axis with T_end.

``experiment show`` draws it as PNG, or as a self-contained HTML page with the trial's facts
and events beside the figure. Blinded (without ``--unblind``) it shows what a blinded export
holds: the color, never the algorithm; what the vehicle did (core.blinding's neutral codes)
instead of the algorithm's own statuses; no commanded acceleration, I* or solver fallbacks.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np

from ..core.blinding import neutral_status
from ..core.metrics import METRICS
from ..core.params import build
from ..core.scene import Geometry
from .replay import Recording, metrics_of

ZONE_BANDS = (  # (name, colour) of the pedestrian's zones, SPEC §2
    ("safe zone", "#e3f1e3"),
    ("near zone", "#fbf0cf"),
    ("crossing zone", "#f8d7d7"),
    ("passed", "#e8e8e8"),
)
X_SHOWN = 40.0  # [m] the x_veh panel's top
PALETTE = ("#4e79a7", "#f28e2b", "#59a14f", "#b07aa1", "#76b7b2", "#edc948", "#9c755f", "#bab0ac", "#ff9da7")


def figure(rec: Recording, other: tuple[str, list] | None = None, unblind: bool = False):
    """The timeline of one recorded trial (a matplotlib Figure); ``other`` = (label, tick records)
    of a counterfactual to draw dashed over the vehicle's panels (unblinded only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = build(Geometry, rec.request.get("geometry"), "start.geometry")
    col = _columns(rec.ticks)
    t = col["t"]
    fig, ax = plt.subplots(
        6, 1, figsize=(11, 12.5), sharex=True, gridspec_kw={"height_ratios": [3, 2, 2, 3, 2, 1.4]}, dpi=110
    )
    fig.suptitle(_title(rec, unblind), fontsize=12, x=0.01, ha="left")
    label, alt = (other[0], _columns(other[1])) if other else ("", None)  # the counterfactual's name and columns

    a = ax[0]  # the vehicle's distance to the conflict point, with the collision zone
    a.axhspan(g.vehicle_clear, g.crosswalk_edge, color="#f8d7d7", label="vehicle in the collision zone")
    a.axhline(g.stop_line, color="#888", lw=0.8, ls=":")
    a.text(t[0], g.stop_line, " stop line", va="bottom", fontsize=8, color="#555")
    a.plot(t, col["x_veh"], color="k", lw=1.4, label="x_veh (recorded)")
    if alt:
        a.plot(alt["t"], alt["x_veh"], color="#c0392b", lw=1.2, ls="--", label=f"x_veh ({label})")
    a.set_ylabel("x_veh [m]\nto the crossing")
    if np.nanmax(col["x_veh"]) > X_SHOWN:  # the approach is a straight line: keep the metres that matter visible
        a.set_ylim(min(np.nanmin(col["x_veh"]), g.vehicle_clear) - 3, X_SHOWN)
        a.text(t[0], X_SHOWN, f" above {X_SHOWN:.0f} m not shown", va="top", fontsize=8, color="#555")
    a.legend(loc="upper right", fontsize=8)

    a = ax[1]
    a.plot(t, col["v_veh"], color="k", lw=1.4, label="v_veh")
    if alt:
        a.plot(alt["t"], alt["v_veh"], color="#c0392b", lw=1.2, ls="--", label=f"v_veh ({label})")
    a.set_ylabel("v_veh [m/s]")
    a.set_ylim(bottom=0)
    a.legend(loc="upper right", fontsize=8)

    a = ax[2]
    if unblind:  # the commanded acceleration is the algorithm's decision
        a.step(t, col["a_cmd"], where="post", color="#4e79a7", lw=1.0, label="a_cmd (commanded)")
    a.plot(t, col["a_veh"], color="k", lw=1.2, label="a_veh (actual)")
    if alt:
        a.step(alt["t"], alt["a_cmd"], where="post", color="#c0392b", lw=1.0, ls="--", label=f"a_cmd ({label})")
    a.axhline(0, color="#888", lw=0.6)
    a.set_ylabel("acceleration\n[m/s²]")
    a.legend(loc="lower right", fontsize=8, ncol=3)

    a = ax[3]  # the pedestrian against the zones
    y = col["y_ped"]
    top, bottom = max(np.nanmax(y), g.near_limit) + 0.5, min(np.nanmin(y), -g.near_limit) - 0.3
    edges = (top, g.near_limit, g.kerb, -g.kerb, bottom)
    for (name, colour), hi, lo in zip(ZONE_BANDS, edges[:-1], edges[1:]):
        a.axhspan(lo, hi, color=colour)
        a.text(1.005, (lo + hi) / 2, name, transform=a.get_yaxis_transform(), fontsize=8, va="center")
    a.plot(t, y, color="k", lw=1.4, label="y_ped")
    a.set_ylim(bottom, top)
    a.set_ylabel("y_ped [m]\nto the lane centre")

    a = ax[4]
    a.plot(t, col["intention"], color="#4e79a7", lw=1.2, label="I (joystick)")
    if unblind:  # I* is IAMPDM's alone
        a.plot(t, col["intention_star"], color="#f28e2b", lw=1.4, ls="--", label="I* (discounted, eq. 10)")
    a.set_ylim(-0.05, 1.08)
    a.set_ylabel("intention")
    a.legend(loc="upper right", fontsize=8)

    _decisions(ax[5], rec.ticks, t, unblind)
    te = _t_end(rec)
    for a in ax:
        a.grid(alpha=0.25)
        if not math.isnan(te):
            a.axvline(te, color="#c0392b", lw=1.1)
    if not math.isnan(te):
        ax[-1].text(te, 0.97, f" T_end {te:.2f} s", color="#c0392b", va="top", fontsize=9, backgroundcolor="white")
    ax[-1].set_xlabel("trial time t [s]")
    ax[-1].set_xlim(t[0], max(t[-1], alt["t"][-1] if alt else t[-1]))
    fig.tight_layout(rect=(0, 0, 0.93, 0.97))
    return fig


def _columns(ticks) -> dict[str, np.ndarray]:
    names = ("t", "x_veh", "v_veh", "a_veh", "a_cmd", "y_ped", "intention", "intention_star")
    return {f: np.array([getattr(r, f) for r in ticks], dtype=float) for f in names}


def _decisions(a, ticks, t, unblind: bool) -> None:
    """The decision in force as coloured spans (one row), fallbacks and watchdog braking marked;
    blinded, what the vehicle did instead."""
    if unblind:
        statuses = [r.status.split(":")[0] for r in ticks]
    else:
        statuses = [neutral_status(r.status, r.a_veh) for r in ticks]
    names = list(dict.fromkeys(statuses))
    colour = {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(names)}
    dt = (t[1] - t[0]) if len(t) > 1 else 1 / 90
    start = 0
    for k in range(1, len(statuses) + 1):
        if k == len(statuses) or statuses[k] != statuses[start]:
            a.broken_barh([(t[start], t[k - 1] - t[start] + dt)], (0.3, 0.45), color=colour[statuses[start]])
            start = k
    fall = [r.t for r in ticks if r.fallback and r.decided] if unblind else []
    if fall:
        a.plot(fall, [0.18] * len(fall), "|", color="#c0392b", ms=9, label="solver fell back")
    stale = [r.t for r in ticks if r.stale]
    if stale:
        a.plot(stale, [0.08] * len(stale), "s", color="k", ms=2.5, label="input stale (watchdog)")
    handles = [matplotlib_patch(colour[n], n) for n in names]
    extra = a.get_legend_handles_labels()[0]
    a.legend(handles=handles + extra, loc="upper center", bbox_to_anchor=(0.5, -0.55), ncol=5, fontsize=8)
    a.set_ylim(0, 1)
    a.set_yticks([])
    a.set_ylabel("decision" if unblind else "vehicle")


def matplotlib_patch(colour: str, label: str):
    from matplotlib.patches import Patch

    return Patch(color=colour, label=label)


def _t_end(rec: Recording) -> float:
    return metrics_of(rec.ticks, rec.request)["T_end"]


def _title(rec: Recording, unblind: bool) -> str:
    info = rec.info or {}
    m = metrics_of(rec.ticks, rec.request)
    parts = [
        rec.trial_id,
        str(info.get("scenario", rec.request.get("scenario", ""))).replace("_", " "),
        f"color {info.get('color') or rec.request.get('color') or '-'}" + (f" = {rec.algorithm}" if unblind else ""),
        f"ended: {rec.end or '?'}",
    ]
    flags = info.get("flags") or []
    metrics = f"T_end {_fmt(m['T_end'])} s   TTC_avg {_fmt(m['TTC_avg'])} s   DST_avg {_fmt(m['DST_avg'])} m/s²"
    return " · ".join(parts) + (f" · flags: {', '.join(flags)}" if flags else "") + "\n" + metrics


def _fmt(v: float) -> str:
    return "n/a" if v is None or math.isnan(v) else f"{v:.2f}"


def write(rec: Recording, out: Path, other: tuple[str, list] | None = None, unblind: bool = False) -> Path:
    """Draw the timeline into ``out`` (.png or .html) and return the path."""
    import matplotlib.pyplot as plt

    out = Path(out)
    if out.suffix.lower() not in (".png", ".html"):
        raise ValueError(f"--out {out}: unknown file type '{out.suffix}'; allowed: .png, .html")
    fig = figure(rec, other, unblind)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".png":
        out.write_bytes(buf.getvalue())
    else:
        out.write_text(_page(rec, buf.getvalue(), unblind))
    return out


def _page(rec: Recording, png: bytes, unblind: bool) -> str:
    esc = html.escape
    info = rec.info or {}
    m = metrics_of(rec.ticks, rec.request)
    facts = {
        "participant": rec.participant,
        "trial": rec.trial_id,
        "scenario": info.get("scenario", ""),
        **({"color / algorithm": f"{info.get('color', '')} / {rec.algorithm}"} if unblind else {}),
        **({} if unblind else {"color": info.get("color", "")}),
        "ended": rec.end,
        "ticks": len(rec.ticks),
        "flags": ", ".join(info.get("flags") or []) or "none",
        **{k: _fmt(m[k]) for k in (*METRICS, "min_distance")},
        **({"solver fallbacks": m["fallbacks"]} if unblind else {}),
    }
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(str(v))}</td></tr>" for k, v in facts.items())
    events = "".join(
        f"<li>t = {_fmt(e['t']) if e.get('t') is not None else '-'} s: {esc(e['event'])}</li>"
        for e in info.get("events", [])
    )
    img = base64.b64encode(png).decode()
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>{esc(rec.trial_id)}</title><style>body{{font-family:sans-serif;margin:1.5em}}"
        "th{text-align:left;padding-right:1em}img{max-width:100%}</style></head><body>"
        f"<h1>Trial {esc(rec.trial_id)}</h1><table>{rows}</table>"
        f"<img alt='timeline' src='data:image/png;base64,{img}'>"
        f"<h2>Events</h2><ul>{events or '<li>none</li>'}</ul></body></html>"
    )
