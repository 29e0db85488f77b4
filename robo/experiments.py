"""The paper's computations as plain functions of declared settings.

Each takes the simulator options, the reward function, the tie rule and γ
explicitly, and returns values or a tidy DataFrame.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from . import batch
from .blockworld import SimulatorOptions, World
from .families import Family
from .mdp import GAMMA, utility, value_iteration
from .policies import extend, random_optimal_policy, random_policy
from .realization import observe, realize
from .rewards import RewardFunction

DEFAULT_OPTIONS = SimulatorOptions()
DEFAULT_REWARD = RewardFunction()


def world_summary(world: World, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                  ties: str = "exact", gamma: float = GAMMA) -> dict:
    """|S_E| and the utilities of the optimal, random and random optimal policies in ``world``."""
    m = realize(world, options, reward)
    return {"n_states": m.n_states,
            "optimal": value_iteration(m, gamma).utility,
            "random": utility(m, random_policy(m.n_states), gamma),
            "random_optimal": utility(m, random_optimal_policy(m, gamma, ties=ties), gamma)}


def generalize(world: World, family: Family, options: SimulatorOptions = DEFAULT_OPTIONS,
               reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA) -> float:
    """:math:`V_{\\mathbf{E}}(\\pi^{rand*})` of ``world``'s random optimal policy over ``family``."""
    m = realize(world, options, reward)
    policy = extend(random_optimal_policy(m, gamma, ties=ties), m.environment)
    return float(batch.cross_utilities(policy[None], observe(family.worlds, options, reward), gamma).mean())


def rank(family: Family, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
         ties: str = "exact", gamma: float = GAMMA, use_symmetry: bool = True) -> pd.DataFrame:
    """Every world of ``family``, the one that generalizes best first (Sect. 8).

    Columns: ``world`` (index in the family), ``blocks``, ``n_states``, ``utility``.
    ``use_symmetry=False`` computes every world and pair on its own (same numbers).
    """
    u, n_states = batch.generalization_utilities(family.worlds, options, reward, gamma, ties,
                                                 family.closed_under_symmetry, use_symmetry=use_symmetry)
    table = pd.DataFrame({"world": np.arange(len(family)), "blocks": [w.blocks for w in family.worlds],
                          "n_states": n_states, "utility": u})
    return table.sort_values("utility", ascending=False, kind="stable").reset_index(drop=True)
