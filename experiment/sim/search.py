"""The search of the tuning: θ's box per algorithm in the unit cube, and the optimisers
(CMA-ES from ``cmaes``; a particle swarm as the baseline the paper's predecessor used),
both with ``cmaes``' ask/tell interface."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from ..core.algorithms import PARAMS
from ..core.params import ConfigError

# θ and its search box per algorithm: (low, high, scale). The paper's θ for IAMPDM; for
# RBDM and NIA their thresholds, rates and acceleration bounds. Every box lies inside the
# parameter's own definition (a test checks it); --range narrows or moves it.
SPACE: dict[str, dict[str, tuple[float, float, str]]] = {
    "iampdm": {
        "w_safe": (1.0, 1e4, "log"),
        "w_com": (0.01, 100.0, "log"),
        "w_ref_ped": (0.01, 100.0, "log"),
        "w_ref_veh": (0.01, 100.0, "log"),
        "d_min": (1.0, 15.0, "lin"),
        "k_d": (0.1, 5.0, "log"),
        "v_max": (8.5, 20.0, "lin"),
        "a_min": (-8.0, -1.0, "lin"),
        "a_max": (0.5, 4.0, "lin"),
    },
    "rbdm": {
        "tau_rb": (1.0, 10.0, "lin"),
        "i_th": (0.1, 0.9, "lin"),
        "v_slow": (0.5, 8.0, "lin"),
        "k_d": (0.1, 5.0, "log"),
        "a_min": (-8.0, -1.0, "lin"),
        "a_max": (0.5, 4.0, "lin"),
    },
    "nia": {
        "tau_nia": (2.0, 12.0, "lin"),
        "t_nia": (1.0, 15.0, "lin"),
        "a_restart": (0.2, 2.0, "lin"),
        "a_min": (-8.0, -1.0, "lin"),
        "a_max": (0.5, 4.0, "lin"),
    },
}
OPTIMIZERS = ("cmaes", "pso")
SIGMA0 = 0.25  # initial step in the unit cube


@dataclasses.dataclass(frozen=True)
class Space:
    """θ's search box in the unit cube: encode/decode, values rounded to 4 significant digits
    so that what is evaluated is exactly what the parameter file says."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    log: tuple[bool, ...]

    def decode(self, u) -> dict[str, float]:
        out = {}
        for n, lo, hi, lg, x in zip(self.names, self.lo, self.hi, self.log, np.clip(u, 0.0, 1.0)):
            v = math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))) if lg else lo + x * (hi - lo)
            out[n] = float(f"{v:.4g}")
        return out

    def encode(self, values: dict[str, float]) -> np.ndarray:
        u = []
        for n, lo, hi, lg in zip(self.names, self.lo, self.hi, self.log):
            v = min(max(values[n], lo), hi)
            u.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) if lg else (v - lo) / (hi - lo))
        return np.array(u)


def space(algorithm: str, ranges: Mapping[str, str] | None = None) -> Space:
    """θ's box for ``algorithm``, with ``--range KEY=LO:HI`` overrides checked against the
    parameter definitions."""
    box = dict(SPACE[algorithm])
    fields = {f.name: f for f in dataclasses.fields(PARAMS[algorithm])}
    for key, text in (ranges or {}).items():
        if key not in box:
            raise ConfigError(f"--range {key}: not tuned for {algorithm}; tuned: {', '.join(box)}")
        try:
            lo, hi = (float(v) for v in str(text).split(":"))
        except ValueError:
            raise ConfigError(f"--range {key}={text}: expected LO:HI, e.g. {key}=1:10") from None
        box[key] = (lo, hi, box[key][2])
    for key, (lo, hi, scale) in box.items():
        m = fields[key].metadata
        if not lo < hi or (m["lo"] is not None and lo < m["lo"]) or (m["hi"] is not None and hi > m["hi"]):
            raise ConfigError(
                f"--range {key}: [{lo}, {hi}] is not allowed; expected LO < HI inside [{m['lo']}, {m['hi']}]"
            )
        if scale == "log" and lo <= 0:
            raise ConfigError(f"--range {key}: a log-scaled range needs LO > 0")
    names = tuple(box)
    return Space(
        names,
        tuple(box[n][0] for n in names),
        tuple(box[n][1] for n in names),
        tuple(box[n][2] == "log" for n in names),
    )


class ParticleSwarm:
    """Global-best particle swarm in the unit cube with the ask/tell interface of ``cmaes.CMA``
    (inertia 0.72, pulls 1.49 each: the constriction values of Clerc and Kennedy)."""

    def __init__(self, mean: np.ndarray, population_size: int, seed: int, w=0.72, c1=1.49, c2=1.49):
        self.rng = np.random.default_rng(seed)
        d = mean.size
        self.x = np.clip(mean + self.rng.normal(0, SIGMA0, (population_size, d)), 0, 1)
        self.x[0] = mean
        self.v = self.rng.normal(0, 0.1, (population_size, d))
        self.best_x, self.best_f = self.x.copy(), np.full(population_size, np.inf)
        self.w, self.c1, self.c2 = w, c1, c2
        self.population_size, self.generation, self._i = population_size, 0, 0

    @property
    def mean(self) -> np.ndarray:
        return self.best_x[int(np.argmin(self.best_f))]  # the swarm's best position

    def ask(self) -> np.ndarray:
        x = self.x[self._i % self.population_size].copy()
        self._i += 1
        return x

    def tell(self, solutions) -> None:
        f = np.array([v for _, v in solutions])
        better = f < self.best_f
        self.best_x[better], self.best_f[better] = self.x[better], f[better]
        g = self.best_x[int(np.argmin(self.best_f))]
        r1, r2 = self.rng.random(self.x.shape), self.rng.random(self.x.shape)
        self.v = self.w * self.v + self.c1 * r1 * (self.best_x - self.x) + self.c2 * r2 * (g - self.x)
        self.x = np.clip(self.x + self.v, 0, 1)
        self.generation, self._i = self.generation + 1, 0


def optimizer(name: str, mean: np.ndarray, popsize: int | None, seed: int):
    if name == "pso":
        return ParticleSwarm(mean, popsize or 4 + int(3 * math.log(mean.size)), seed)
    import cmaes

    bounds = np.array([[0.0, 1.0]] * mean.size)
    return cmaes.CMA(mean=np.clip(mean, 0, 1), sigma=SIGMA0, bounds=bounds, seed=seed, population_size=popsize)
