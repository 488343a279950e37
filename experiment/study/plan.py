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
    """The order of block ``block``'s scenarios for participant ``index`` (block from 1)."""
    names = protocol.blocks[block - 1].scenarios
    orders = list(itertools.permutations(names))
    n_keys = len(list(itertools.permutations(protocol.algorithms)))
    # block b changes order every n_keys·|orders|^(b-1) participants: every combination
    # of the blocks' orders meets every color key equally often
    period = n_keys * len(orders) ** (block - 1)
    return orders[(index // period) % len(orders)] if len(orders) > 1 else orders[0]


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
        for _s_i, scenario in enumerate(scenario_order(protocol, index, b)):
            rng = np.random.default_rng([seed, index, b, protocol.blocks[b - 1].scenarios.index(scenario)])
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
