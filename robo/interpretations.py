"""Every combination of the paper's open readings, scored against the numbers the text determines.

The text of Sect. 3 leaves seven choices open (see :class:`SimulatorOptions`,
:class:`RewardFunction` and :func:`robo.policies.optimal_actions`). The
literal reading (turn-and-move, bump turns, every free pose, printed
inequalities) gives 19.750 and -4.960 for the empty world, not the printed
19.264 and -4.473. Scoring all 192 combinations against the ten numbers
below that depend on no missing figure picks the defaults. Only six
combinations match all ten at the printed precision, and they differ only in
readings that coincide under the others:

- ``lateral="turn"``: left/right turn 90 degrees and move;
- ``bump="turn"``: a blocked left/right still turns;
- ``states="reachable"``: S_E holds the readings the robot can be in after a move;
- ``inequalities="strict"``: +1 for d < -1, -1 for d > 0;
- ``precedence="reward"``: +1 wins, as printed;
- ``estimate``: ``"reachable"`` or ``"all"``. With turn-and-move and turning
  bumps a pose is unreachable exactly when its back sensor reads 5 and its
  front does not, so no unreachable pose shares a reading with a reachable
  one and the two coincide. (So would weighting poses by how many moves lead
  into them: that count depends only on which neighbours are blocked, which
  the sensors show.) Weighting by the long-run visits of a random walk,
  ``"stationary"``, does not match.
- ``ties``: any; exact ties in this blockworld are exact in floating point too.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np
import pandas as pd

from .blockworld import BUMP, ESTIMATE, LATERAL, STATES, SimulatorOptions, World
from .families import parse_family
from .mdp import GAMMA
from .policies import TIES
from .realization import observe
from .rewards import INEQUALITIES, PRECEDENCE, RewardFunction

READINGS = {"lateral": LATERAL, "bump": BUMP, "states": STATES, "estimate": ESTIMATE,
            "inequalities": INEQUALITIES, "precedence": PRECEDENCE, "ties": TIES}
DEFAULTS = {"lateral": "turn", "bump": "turn", "states": "reachable", "estimate": "reachable",
            "inequalities": "strict", "precedence": "reward", "ties": "exact"}


@dataclass(frozen=True)
class Target:
    key: str
    section: str
    quantity: str
    published: float
    decimals: int = 3


TARGETS = (
    Target("empty_optimal", "Ex. 3", "V(π*) in the empty world B0", 19.264),
    Target("empty_random", "Ex. 3", "V(π_rand) in the empty world B0", -4.473),
    Target("one_block_min", "9.2", "lowest one-block utility", 13.584),
    Target("one_block_max", "9.2", "highest one-block utility", 14.873),
    Target("one_block_n_best", "9.2", "number of best one-block worlds", 8, 0),
    Target("one_block_best_states", "9.2", "states of the best one-block world", 100, 0),
    Target("one_block_states_min", "9.2", "fewest states, one block", 65, 0),
    Target("one_block_states_max", "9.2", "most states, one block", 104, 0),
    Target("two_block_states_min", "9.3", "fewest states, two blocks", 51, 0),
    Target("two_block_states_max", "9.3", "most states, two blocks", 143, 0),
)


def combinations():
    """Every combination of the readings, as dicts, the defaults first."""
    keys = list(READINGS)
    values = [sorted(READINGS[k], key=lambda v, k=k: v != DEFAULTS[k]) for k in keys]
    return [dict(zip(keys, combo)) for combo in product(*values)]


LITERAL = {**DEFAULTS, "states": "all", "inequalities": "literal"}  # the text as printed


def neighbourhood():
    """The defaults, every combination one change away from them, and the literal reading."""
    out = [dict(DEFAULTS)]
    for key, values in READINGS.items():
        out += [{**DEFAULTS, key: v} for v in values if v != DEFAULTS[key]]
    return out + [dict(LITERAL)]


def settings(reading: dict) -> dict:
    """The keyword arguments of :mod:`robo.experiments` for one combination."""
    return dict(options=SimulatorOptions(reading["lateral"], reading["bump"], reading["states"], reading["estimate"]),
                reward=RewardFunction(inequalities=reading["inequalities"], precedence=reading["precedence"]),
                ties=reading["ties"])


def measure(reading: dict, gamma: float = GAMMA) -> dict:
    """The ten text-determined quantities under one combination of readings."""
    from .experiments import rank, world_summary
    s = settings(reading)
    empty = world_summary(World(), **s, gamma=gamma)
    one = rank(parse_family("one-block"), **s, gamma=gamma)
    rounded = one.utility.round(3)
    best = one[rounded == rounded.max()]
    two = _state_counts(reading["lateral"], reading["bump"], reading["states"])
    return {"empty_optimal": empty["optimal"], "empty_random": empty["random"],
            "one_block_min": one.utility.min(), "one_block_max": one.utility.max(),
            "one_block_n_best": len(best), "one_block_best_states": int(best.n_states.iloc[0]),
            "one_block_states_min": int(one.n_states.min()), "one_block_states_max": int(one.n_states.max()),
            "two_block_states_min": int(two.min()), "two_block_states_max": int(two.max())}


@lru_cache(maxsize=None)
def _state_counts(lateral: str, bump: str, states: str) -> np.ndarray:
    """|S_E| of every two-block world; it does not depend on the other readings."""
    return observe(parse_family("two-block").worlds, SimulatorOptions(lateral, bump, states)).n_states


def matches(target: Target, value: float) -> bool:
    """Equal at the printed precision."""
    return round(float(value), target.decimals) == round(target.published, target.decimals)


def score(readings=None, gamma: float = GAMMA, progress=None) -> pd.DataFrame:
    """One row per combination: its readings, the ten quantities and how many match."""
    readings = combinations() if readings is None else readings
    rows = []
    for reading in (readings if progress is None else progress(readings)):
        values = measure(reading, gamma)
        rows.append({**reading, **values, "matches": sum(matches(t, values[t.key]) for t in TARGETS)})
    table = pd.DataFrame(rows)
    table["default"] = np.all([table[k] == v for k, v in DEFAULTS.items()], axis=0)
    return table.sort_values("matches", ascending=False, kind="stable").reset_index(drop=True)


def readings_table() -> pd.DataFrame:
    """Each open reading: its default and the alternatives."""
    return pd.DataFrame([{"reading": k, "default": DEFAULTS[k],
                          "alternatives": ", ".join(v for v in READINGS[k] if v != DEFAULTS[k])} for k in READINGS])
