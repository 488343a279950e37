"""Which trials are the objective data, and the algorithms compared at each level of a
protocol's factors (issue 22): a condition ``crossing-fast-near`` counts for ``speed=fast``
and for ``distance=near``, so each factor's table pools the others' levels."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from .tables import kruskal_table, scenario_table

DELAYED = ("delayed_crossing", "delayed_remaining")  # SPEC §8: only scenarios 3 and 4 are objective data


def objective_scenarios(planned) -> list[str]:
    """The scenarios whose trials are the objective data: the paper's delayed ones (SPEC §8)
    where a protocol plans them, else every scenario it plans (a lab's own study)."""
    return [sc for sc in DELAYED if sc in planned] or sorted(planned)


def study_factors(paths: Sequence[str | None]) -> dict[str, dict[str, str]]:
    """factor -> {condition: level} of the participants' protocol; {} when it has no factors,
    or when its file is gone or no longer loads (the per-condition tables stay)."""
    from ..core.params import ConfigError
    from ..study.protocol import load_protocol

    path = next((p for p in paths if p), None)
    try:
        protocol = load_protocol(Path(path)) if path else None
    except (OSError, ConfigError):
        return {}
    if protocol is None or not protocol.factors:
        return {}
    names = list(protocol.factors)
    conditions = {n: sc.levels for n, sc in protocol.scenarios.items() if sc.levels}
    return {f: {c: levels[i] for c, levels in conditions.items()} for i, f in enumerate(names)}


def by_factor(
    trials: pd.DataFrame, factors: Mapping[str, Mapping[str, str]], objective: Callable[..., tuple[dict, dict]]
) -> dict[str, dict[str, Any]]:
    """factor -> {"<factor>=<level>": compare() per metric}, the trials of every condition at that level."""
    out = {}
    for name, level_of in factors.items():
        labels = trials["scenario"].map(lambda c, f=name, of=level_of: f"{f}={of[c]}" if c in of else "")
        levels = list(dict.fromkeys(f"{name}={v}" for v in level_of.values()))
        out[name] = objective(trials.assign(scenario=labels), levels)[0]
    return out


def factor_tables(results: Mapping[str, dict[str, Any]]) -> dict[str, pd.DataFrame]:
    """Per factor: μ and σ of each metric per level and algorithm, and Kruskal–Wallis per level."""
    tables = {}
    for name, obj in results.items():
        means = [scenario_table(r).assign(level=lv.split("=", 1)[1]) for lv, r in obj.items()]
        tables[f"factor_{name}"] = pd.concat(means, ignore_index=True)[["level", "row", "T_end", "TTC_avg", "DST_avg"]]
        kruskal = kruskal_table(obj).rename(columns={"scenario": "level"})
        tables[f"factor_{name}_kruskal"] = kruskal.assign(level=kruskal["level"].str.split("=", n=1).str[1])
    return tables
