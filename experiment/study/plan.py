"""The plan of one participant: a pure function of (protocol, participant index, seed).

Counterbalancing across participants (SPEC §8):
- the color key: participants come in groups of 6 consecutive indices, and each group
  gets the 6 permutations of the three algorithms in an order drawn from the study's
  secret (study.registry), so every group sees each key once, yet nobody without the
  secret can tell a participant's key from the protocol, the seed and the trials they saw.
  Without a secret (virtual cohorts, who blind nobody) the permutations come in turn;
- each block's scenario order cycles through its orders, with a period that is a
  multiple of 6, so it is balanced across participants *and* within every color key;
- within a scenario, each algorithm's repetitions come in an order drawn from a
  generator seeded by (seed, index, block, scenario): random, but reproducible.

The plan is plain data; the color key is returned separately, and the plan itself
names colors only, so it can be shown without unblinding anyone.
"""

from __future__ import annotations

import hashlib
import hmac
import itertools
from dataclasses import dataclass

import numpy as np

from .protocol import Protocol


@dataclass(frozen=True)
class PlannedTrial:
    index: int  # position in the session, from 0
    block: int  # from 1
    scenario: str
    color: str


def color_key(protocol: Protocol, index: int, secret: bytes | None = None) -> dict[str, str]:
    """color → algorithm for participant ``index``: with ``secret``, the permutation at its
    place in its group's secret order; without, the permutations in turn."""
    perms = list(itertools.permutations(sorted(protocol.algorithms)))
    group, place = divmod(index, len(perms))
    if secret is not None:
        digest = hmac.new(secret, f"color-key/{protocol.study}/{group}".encode(), hashlib.sha256).digest()
        order = np.random.default_rng(int.from_bytes(digest, "big")).permutation(len(perms))
        place = int(order[place])
    return dict(zip(protocol.colors, perms[place]))


def scenario_order(protocol: Protocol, index: int, block: int) -> tuple[str, ...]:
    """The order of block ``block``'s scenarios (its conditions, with factors) for participant
    ``index`` (block from 1): every order in turn, or with within-subject factors the rows of
    a balanced Latin square (so each condition follows each other equally often)."""
    names = block_conditions(protocol, index, block)
    within = any(f.assign == "within" for f in protocol.factors.values())
    orders = latin_square(names) if within else list(itertools.permutations(names))
    n_keys = len(list(itertools.permutations(protocol.algorithms)))
    # block b changes order every n_keys·|orders|^(b-1) participants: every combination
    # of the blocks' orders meets every color key equally often
    period = n_keys * len(orders) ** (block - 1)
    return orders[(index // period) % len(orders)] if len(orders) > 1 else orders[0]


def block_conditions(protocol: Protocol, index: int, block: int) -> tuple[str, ...]:
    """Block ``block``'s scenarios, or with factors its conditions for participant ``index``:
    each scenario at every level of the within-subject factors and at the participant's level
    of each between-subject one."""
    names = protocol.blocks[block - 1].scenarios
    if not protocol.factors:
        return names
    mine = between_levels(protocol, index)
    options = [tuple(f.levels) if f.assign == "within" else (mine[n],) for n, f in protocol.factors.items()]
    return tuple("-".join((s, *levels)) for s in names for levels in itertools.product(*options))


def between_levels(protocol: Protocol, index: int) -> dict[str, str]:
    """Participant ``index``'s level of each between-subject factor: the combinations in turn,
    each held by n_keys consecutive participants, so every color key meets every level."""
    between = {n: tuple(f.levels) for n, f in protocol.factors.items() if f.assign == "between"}
    n_keys = len(list(itertools.permutations(protocol.algorithms)))
    combos = list(itertools.product(*between.values()))
    return dict(zip(between, combos[(index // n_keys) % len(combos)])) if between else {}


def latin_square(names: tuple[str, ...]) -> list[tuple[str, ...]]:
    """The rows of a balanced Latin square of ``names`` (Williams 1949): each name at each
    position once, and after each other name once (n even; for n odd, with the rows reversed)."""
    n = len(names)
    first = [0] + [(k + 1) // 2 if k % 2 else n - k // 2 for k in range(1, n)]
    rows = [[(c + r) % n for c in first] for r in range(n)]
    rows += [row[::-1] for row in rows] if n % 2 else []
    return [tuple(names[i] for i in row) for row in rows]


def make_plan(
    protocol: Protocol, index: int, seed: int, secret: bytes | None = None
) -> tuple[list[PlannedTrial], dict[str, str]]:
    """The trials of participant ``index`` in session order, and their color key (drawn
    from the study's ``secret``; None: the public order of virtual cohorts)."""
    if index < 0:
        raise ValueError("participant index must be >= 0")
    key = color_key(protocol, index, secret)
    colors = list(protocol.colors)
    trials: list[PlannedTrial] = []
    for b, block in enumerate(protocol.blocks, start=1):
        names = block_conditions(protocol, index, b)
        for scenario in scenario_order(protocol, index, b):
            rng = np.random.default_rng([seed, index, b, names.index(scenario)])
            sequence = [c for c in colors for _ in range(block.repetitions)]
            rng.shuffle(sequence)
            trials += [PlannedTrial(len(trials) + k, b, scenario, c) for k, c in enumerate(sequence)]
    return trials, key


def plan_json(participant: str, seed: int, trials: list[PlannedTrial], key: dict[str, str] | None = None) -> dict:
    """The plan as `experiment plan --json` prints it: each trial's number (plan index + 1, as
    the terminal, the monitor, replay and show name it) and place; algorithms only when unblinded."""
    rows = []
    for t in trials:
        row = {"trial": t.index + 1, "index": t.index, "block": t.block, "scenario": t.scenario, "color": t.color}
        if key is not None:
            row["algorithm"] = key[t.color]
        rows.append(row)
    return {"participant": participant, "seed": seed, "trials": rows}
