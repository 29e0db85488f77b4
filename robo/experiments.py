"""The paper's computations as plain functions of declared settings.

Each takes the simulator options, the reward function, the tie rule and γ
explicitly, and returns values or a tidy DataFrame.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from . import batch
from .blockworld import SimulatorOptions, World
from .families import Family, parse_family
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
         ties: str = "exact", gamma: float = GAMMA, engine=None) -> pd.DataFrame:
    """Every world of ``family``, the one that generalizes best first (Sect. 8).

    Columns: ``world`` (index in the family), ``blocks``, ``n_states``, ``utility``.
    With ``engine`` (a :class:`robo.distributed.Engine`) the work runs in
    resumable chunks on Dask, with the same numbers, and ``table.attrs["cost"]``
    holds the run's :class:`robo.distributed.Cost`; without, in this process.
    """
    if engine is None:
        u, n_states = batch.generalization_utilities(family.worlds, options, reward, gamma, ties,
                                                     family.closed_under_symmetry)
    else:
        from . import distributed
        res = distributed.generalization_utilities(family.worlds, options, reward, gamma, ties,
                                                   family.closed_under_symmetry, engine)
        table = _table(family.worlds, res.n_states, res.utility)
        table.attrs["cost"] = res.cost
        return table
    return _table(family.worlds, n_states, u)


def transfer(sources: Sequence[World], family: Family, options: SimulatorOptions = DEFAULT_OPTIONS,
             reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA,
             engine=None) -> pd.DataFrame:
    """The random optimal policy of each source world, evaluated over ``family``, best first.

    For instance the best one- and two-block worlds over the three-block
    family. Columns: ``world`` (index in ``sources``), ``blocks``,
    ``n_states`` (|S_E| of the source world itself), ``utility``
    (:math:`V_{\\mathbf{E}}(\\pi^{rand*})` over ``family``). ``engine`` as in :func:`rank`.
    """
    sources = list(sources)
    own = observe(sources, options, reward)
    policies = batch.train(own, gamma, ties)
    if engine is None:
        u = batch.family_utilities(policies, family.worlds, options, reward, gamma)
    else:
        from . import distributed
        u = distributed.family_utilities(policies, family.worlds, options, reward, gamma, engine).utility
    return _table(sources, own.n_states, u)


def best_by_blocks(family: Family, table: pd.DataFrame, sources: Sequence[str] = ("one-block", "two-block"),
                   options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                   ties: str = "exact", gamma: float = GAMMA, engine=None) -> pd.DataFrame:
    """The best world of each family in ``sources`` and of ``family`` itself, all evaluated over ``family``.

    ``table`` is :func:`rank` of ``family``; each source family is ranked over
    itself and its best world's random optimal policy is evaluated over
    ``family`` (:func:`transfer`). Columns: ``source`` (the family the world
    is best in), ``n_blocks``, ``blocks``, ``n_states``, ``utility`` (over
    ``family``). Does Sect. 9.1's trend, better with more blocks up to three,
    hold? Compare the utilities down the table.
    """
    best = [rank(parse_family(name), options, reward, ties, gamma).iloc[0] for name in sources]
    moved = transfer([World(b.blocks) for b in best], family, options, reward, ties, gamma, engine)
    rows = [{"source": name, "blocks": moved.blocks[i], "n_states": int(moved.n_states[i]),
             "utility": float(moved.utility[i])} for name, i in zip(sources, np.argsort(moved.world.to_numpy()))]
    top = table.iloc[0]
    rows.append({"source": family.name, "blocks": top.blocks, "n_states": int(top.n_states), "utility": float(top.utility)})
    out = pd.DataFrame(rows)
    out.insert(1, "n_blocks", [len(b) for b in out.blocks])
    return out


def _table(worlds, n_states, utility) -> pd.DataFrame:
    table = pd.DataFrame({"world": np.arange(len(worlds)), "blocks": [w.blocks for w in worlds],
                          "n_states": np.asarray(n_states), "utility": np.asarray(utility)})
    return table.sort_values("utility", ascending=False, kind="stable").reset_index(drop=True)
