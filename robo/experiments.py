"""The paper's computations as plain functions of declared settings.

Each takes the simulator options, the reward function, the tie rule and γ
explicitly, and returns values or a tidy DataFrame.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from typing import Sequence

import numpy as np
import pandas as pd

from . import batch
from .blockworld import ACTIONS, SENSORS, SIZE, SimulatorOptions, World, decode
from .families import Family, parse_family, random_worlds
from .mdp import GAMMA, evaluate, utility
from .policies import extend, optimal_policy, optimal_values, random_optimal_policy, random_policy, restrict
from .realization import observe, realize
from .rewards import RewardFunction
from .symmetry import MIRROR_ACTIONS, classes, mirror_states

DEFAULT_OPTIONS = SimulatorOptions()
DEFAULT_REWARD = RewardFunction()


def world_summary(world: World, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                  ties: str = "exact", gamma: float = GAMMA) -> dict:
    """|S_E| and the utilities of the optimal, random and random optimal policies in ``world``.

    Each utility is an exact policy evaluation; "optimal" is that of a deterministic optimal policy
    (:func:`robo.policies.optimal_policy`), so it equals "random_optimal" up to round-off.
    """
    m = realize(world, options, reward)
    return {"n_states": m.n_states,
            "optimal": utility(m, optimal_policy(m, gamma, ties=ties), gamma),
            "random": utility(m, random_policy(m.n_states), gamma),
            "random_optimal": utility(m, random_optimal_policy(m, gamma, ties=ties), gamma)}


def generalize(world: World, family: Family, options: SimulatorOptions = DEFAULT_OPTIONS,
               reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA) -> float:
    """:math:`V_{\\mathbf{E}}(\\pi^{rand*})` of ``world``'s random optimal policy over ``family``."""
    m = realize(world, options, reward)
    policy = extend(random_optimal_policy(m, gamma, ties=ties), m.environment)
    return float(batch.cross_utilities(policy[None], observe(family.worlds, options, reward), gamma).mean())


def rank(family: Family, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
         ties: str = "exact", gamma: float = GAMMA, engine=None, use_symmetry: bool = True) -> pd.DataFrame:
    """Every world of ``family``, the one that generalizes best first (Sect. 8).

    Columns: ``world`` (index in the family), ``blocks``, ``n_states``, ``utility``.
    With ``engine`` (a :class:`robo.distributed.Engine`) the work runs in
    resumable chunks on Dask, with the same numbers, and ``table.attrs["cost"]``
    holds the run's :class:`robo.distributed.Cost`; without, in this process.
    ``use_symmetry=False`` computes every world and pair on its own (same numbers, far slower).
    """
    if engine is None:
        u, n_states = batch.generalization_utilities(family.worlds, options, reward, gamma, ties,
                                                     family.closed_under_symmetry, use_symmetry=use_symmetry)
    else:
        from . import distributed
        res = distributed.generalization_utilities(family.worlds, options, reward, gamma, ties,
                                                   family.closed_under_symmetry, engine, use_symmetry)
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
    rows = _best_over(family, sources, (), options, reward, ties, gamma, engine)
    top = table.iloc[0]
    rows.append({"source": family.name, "blocks": top.blocks, "n_states": int(top.n_states), "utility": float(top.utility)})
    return _by_blocks(rows)


def _best_over(family, sources, extra, options, reward, ties, gamma, engine=None) -> list[dict]:
    """Rows of the best world of each source family, then of each ``(name, world)`` of ``extra``, over ``family``."""
    best = [World(rank(parse_family(name), options, reward, ties, gamma).iloc[0].blocks) for name in sources]
    names = list(sources) + [name for name, _ in extra]
    moved = transfer(best + [w for _, w in extra], family, options, reward, ties, gamma, engine)
    return [{"source": name, "blocks": moved.blocks[i], "n_states": int(moved.n_states[i]),
             "utility": float(moved.utility[i])} for name, i in zip(names, np.argsort(moved.world.to_numpy()))]


def _by_blocks(rows) -> pd.DataFrame:
    out = pd.DataFrame(rows)
    out.insert(1, "n_blocks", [len(b) for b in out.blocks])
    return out


def three_block_record() -> dict:
    """The recorded full three-block run, ``robo/data/three_block_full_run.json`` (its keys are documented there)."""
    import json
    from importlib import resources
    return json.loads(resources.files("robo").joinpath("data", "three_block_full_run.json").read_text())


def recorded_trend(sources: Sequence[str] = ("one-block", "two-block"), options: SimulatorOptions = DEFAULT_OPTIONS,
                   reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA) -> pd.DataFrame:
    """:func:`best_by_blocks` over the whole recorded family (every three-block world), in this process.

    The best world of each source family and the recorded run's best world
    (:func:`three_block_record`), each world's random optimal policy
    evaluated over the whole family, in chunks (:func:`robo.batch.family_utilities`);
    the recorded world is evaluated again, not copied, so its ``utility``
    checks the record's. ``table.attrs``: ``seconds`` of wall time and
    ``recorded_utility``, the record's number.
    """
    import time
    start = time.perf_counter()
    record = three_block_record()
    family = parse_family(record["family"])
    top = World.parse(record["best"][0]["blocks"].split())
    out = _by_blocks(_best_over(family, sources, [(f"{family.name} (recorded best)", top)], options, reward, ties,
                                gamma))
    out.attrs.update(seconds=time.perf_counter() - start, recorded_utility=record["best"][0]["utility"])
    return out


def trend_verdict(table: pd.DataFrame) -> str:
    """Sect. 9.1's trend in words, from :func:`best_by_blocks` or :func:`recorded_trend` (rows by number of blocks)."""
    u = table.utility.to_numpy()
    if (np.diff(u) > 0).all():
        return "More blocks train better here, as the paper's first experiment suggests up to three."
    return "The order is not monotone in the number of blocks here."


def matches_record(record: dict, params: dict) -> bool:
    """Whether a chapter's parameters ``params`` hold every setting the record ran with (``record["settings"]``)."""
    return all(params.get(name) == value for name, value in record["settings"].items())


def recorded_trend_notes(trend: pd.DataFrame, record: dict, params: dict) -> dict:
    """Sentences on :func:`recorded_trend`'s table: ``check`` (does the re-evaluated best world give the recorded
    utility, at three decimals?) and ``settings`` (a warning when ``params`` differ from the record's settings)."""
    again, recorded = float(trend.utility.iloc[-1]), trend.attrs["recorded_utility"]
    check = f"Evaluated again here, the recorded best world scores {again:.3f}, " + (
        "as recorded." if round(again, 3) == round(recorded, 3) else f"where the record has {recorded:.3f}.")
    settings = "" if matches_record(record, params) else (
        "This page's settings differ from those of the recorded run, so the recorded best world need not be the "
        "best three-block world under them.")
    return {"check": check, "settings": settings}


def _table(worlds, n_states, utility) -> pd.DataFrame:
    table = pd.DataFrame({"world": np.arange(len(worlds)), "blocks": [w.blocks for w in worlds],
                          "n_states": np.asarray(n_states), "utility": np.asarray(utility)})
    return table.sort_values("utility", ascending=False, kind="stable").reset_index(drop=True)


# --- Examples 1-4: a few named worlds -------------------------------------------------------

def example_tables(worlds: dict, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                   ties: str = "exact", gamma: float = GAMMA, tie_rule: str = "first") -> dict:
    """Tables (1), (2) and Example 3's table for worlds ``{"B0": ..., "B1": ..., "B2": ..., "B3": ...}``.

    Returns DataFrames indexed by world name: ``table1`` (columns ``pi_1*``,
    ``pi_i*``, ``pi_i^rand``), ``table2`` (``pi_1^rand*`` in place of ``pi_1*``)
    and ``example3`` (rows B2, B0; columns ``pi_2*``, ``pi_0*``, ``pi_i^rand``),
    plus ``b2_optimal_in_b0``: whether the extended π₂* is optimal in B0.
    """
    ms = {name: realize(w, options, reward) for name, w in worlds.items()}
    star = {name: extend(optimal_policy(m, gamma, tie_rule=tie_rule, ties=ties), m.environment) for name, m in ms.items()}
    rand_star = extend(random_optimal_policy(ms["B1"], gamma, ties=ties), ms["B1"].environment)
    rand = {name: utility(m, random_policy(m.n_states), gamma) for name, m in ms.items()}

    def in_world(policy, name):
        return utility(ms[name], restrict(policy, ms[name].environment), gamma)

    own = {name: in_world(star[name], name) for name in ms}  # exact V(π_i*), not value iteration's mean

    rows = ["B1", "B2", "B3"]
    table1 = pd.DataFrame({"pi_1*": [in_world(star["B1"], b) for b in rows], "pi_i*": [own[b] for b in rows],
                           "pi_i^rand": [rand[b] for b in rows]}, index=rows)
    table2 = pd.DataFrame({"pi_1^rand*": [in_world(rand_star, b) for b in rows], "pi_i*": [own[b] for b in rows],
                           "pi_i^rand": [rand[b] for b in rows]}, index=rows)
    example3 = pd.DataFrame({"pi_2*": [in_world(star["B2"], b) for b in ("B2", "B0")],
                             "pi_0*": [in_world(star["B0"], b) for b in ("B2", "B0")],
                             "pi_i^rand": [rand[b] for b in ("B2", "B0")]}, index=["B2", "B0"])
    v0 = optimal_values(ms["B0"], gamma)[0]
    b2_in_b0 = evaluate(ms["B0"], restrict(star["B2"], ms["B0"].environment), gamma)
    return {"table1": table1, "table2": table2, "example3": example3,
            "b2_optimal_in_b0": bool(np.abs(b2_in_b0 - v0).max() < 1e-8),
            "b0_optimal_in_b2": bool(np.abs(evaluate(ms["B2"], restrict(star["B0"], ms["B2"].environment), gamma)
                                            - optimal_values(ms["B2"], gamma)[0]).max() < 1e-8)}


# --- Sect. 9.1: how many blocks? -------------------------------------------------------------

def how_many_blocks(max_blocks: int = 10, worlds_per_count: int = 10, runs: int = 30, seed: int = 0,
                    options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                    ties: str = "exact", gamma: float = GAMMA) -> pd.DataFrame:
    """Sect. 9.1, repeated over independent runs.

    Each run draws ``worlds_per_count`` random worlds for each number of blocks
    1..``max_blocks`` (one family of their realizations), and averages the
    family utility of the random optimal policies of the n-block worlds.
    Run ``r`` uses the ``r``-th child of ``numpy.random.SeedSequence(seed)``.
    Columns: ``run``, ``n_blocks``, ``utility``.
    """
    rows = []
    for run, child in enumerate(np.random.SeedSequence(seed).spawn(runs)):
        rng = np.random.default_rng(child)
        counts = np.repeat(np.arange(1, max_blocks + 1), worlds_per_count)
        worlds = [w for n in range(1, max_blocks + 1) for w in random_worlds(n, worlds_per_count, rng)]
        u, _ = batch.generalization_utilities(worlds, options, reward, gamma, ties)
        for n in range(1, max_blocks + 1):
            rows.append({"run": run, "n_blocks": n, "utility": float(u[counts == n].mean())})
    return pd.DataFrame(rows)


# --- Sect. 9.3: symmetry counts ----------------------------------------------------------------

SUBGROUPS = {  # the subgroups of the symmetry of the square, up to conjugacy (see robo.symmetry)
    "identity only": (0,), "half turn": (0, 2), "one mirror (left-right)": (0, 4),
    "one diagonal mirror": (0, 7), "rotations": (0, 1, 2, 3), "half turn and both axis mirrors": (0, 2, 4, 6),
    "half turn and both diagonal mirrors": (0, 2, 5, 7), "all eight symmetries": tuple(range(8)),
}


def symmetry_counts(worlds, options: SimulatorOptions = DEFAULT_OPTIONS) -> pd.DataFrame:
    """How many classes a family falls into under each subgroup, and how many distinct realizations it has.

    Columns: ``reduction``, ``classes``.
    """
    rows = [{"reduction": name, "classes": int(classes(worlds, g).max() + 1)} for name, g in SUBGROUPS.items()]
    plain, mirrored = distinct_realizations(worlds, options)
    rows.append({"reduction": "distinct realizations", "classes": plain})
    rows.append({"reduction": "distinct realizations up to a mirror", "classes": mirrored})
    return pd.DataFrame(rows)


P_TOLERANCE = 1e-9  # realizations whose P differ by less are the same: long-run weights carry rounding noise


def distinct_realizations(worlds, options: SimulatorOptions = DEFAULT_OPTIONS) -> tuple[int, int]:
    """How many distinct realizations (S_E and P) the worlds have, and how many up to a mirror."""
    realizations = observe(worlds, options)
    plain, mirrored = {}, {}  # (S_E, support of P) -> the P of the distinct realizations seen with it
    for w in range(len(worlds)):
        states, P = realizations.local_states(w), realizations.transitions(w)
        image = mirror_states(states, options.sensor_range)
        order = np.argsort(image)
        mirror = (image[order], P[MIRROR_ACTIONS][:, order][:, :, order])
        if not _seen(plain, states, P):
            _add(plain, states, P)
        if not (_seen(mirrored, states, P) or _seen(mirrored, *mirror)):
            _add(mirrored, states, P)
    return sum(map(len, plain.values())), sum(map(len, mirrored.values()))


def _seen(seen: dict, states, P) -> bool:
    return any(np.abs(P - other).max() < P_TOLERANCE for other in seen.get((states.tobytes(), (P > 0).tobytes()), ()))


def _add(seen: dict, states, P) -> None:
    seen.setdefault((states.tobytes(), (P > 0).tobytes()), []).append(P)


# --- Sects. 2-3: one world's states and transitions ---------------------------------------------

def states_table(world: World, options: SimulatorOptions = DEFAULT_OPTIONS) -> pd.DataFrame:
    """S_E of a world: each state's number, its reading and how many poses show it."""
    R = observe([world], options)
    shown = R.pose_state[0][R.pose_state[0] >= 0]
    readings = decode(R.states, options.sensor_range)
    return pd.DataFrame({"state": R.states, **{name: readings[:, i] for i, name in enumerate(SENSORS)},
                         "poses": np.bincount(shown, minlength=R.states.size)})


def transitions_table(world: World, state: int, options: SimulatorOptions = DEFAULT_OPTIONS,
                      reward: RewardFunction = DEFAULT_REWARD) -> pd.DataFrame:
    """Every successor of one state: action, successor reading, P(s'|a,s) and R(s',a,s)."""
    m = realize(world, options, reward)
    i = int(m.environment.index([state])[0])
    if i < 0:
        raise ValueError(f"state {state} is not in S_E of this world")
    rows = []
    for a, name in enumerate(ACTIONS):
        for j in np.flatnonzero(m.P[a, i] > 0):
            rows.append({"action": name, "successor": tuple(int(x) for x in decode(m.states[j], options.sensor_range)),
                         "P": m.P[a, i, j], "R": m.R[a, i, j]})
    return pd.DataFrame(rows)


def most_ambiguous_state(world: World, options: SimulatorOptions = DEFAULT_OPTIONS) -> int:
    """The state with the most possible successors over all actions (ties: the smallest number)."""
    m = realize(world, options)
    spread = (m.P > 0).sum(-1).sum(0)
    return int(m.states[np.argmax(spread)])


# --- Sect. 6: random optimal against deterministic optimal policies ------------------------------

def policy_comparison(family: Family, options: SimulatorOptions = DEFAULT_OPTIONS,
                      reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA,
                      tie_rule: str = "first") -> pd.DataFrame:
    """For every world of the family: V_E of its random optimal and of one deterministic optimal policy.

    Columns: ``world``, ``blocks``, ``n_states``, ``random_optimal``, ``deterministic``,
    ``optimal_actions`` (mean |A*(s)| over its states).
    """
    R = observe(family.worlds, options, reward)
    m = batch.union(R)
    mask = batch.optimal_actions(m, gamma, ties=ties)
    rand = batch.extend(mask / mask.sum(1, keepdims=True), R)
    det = batch.extend(batch.optimal_policies(m, gamma, tie_rule, ties=ties), R)
    U = batch.cross_utilities(np.concatenate([rand, det]), R, gamma)
    W = len(family)
    return pd.DataFrame({"world": np.arange(W), "blocks": [w.blocks for w in family.worlds], "n_states": R.n_states,
                         "random_optimal": U[:W].mean(1), "deterministic": U[W:].mean(1),
                         "optimal_actions": np.add.reduceat(mask.sum(1), R.offsets[:-1]) / R.n_states})


def random_policy_utilities(world: World, n_policies: int, seed: int | np.random.Generator,
                            options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                            gamma: float = GAMMA) -> np.ndarray:
    """Utilities of ``n_policies`` random stochastic policies (rows drawn from a flat Dirichlet).

    ``seed`` is an integer or a ``numpy.random.Generator`` (used as it is, so it advances).
    """
    m = realize(world, options, reward)
    rng = np.random.default_rng(seed)
    return np.array([utility(m, rng.dirichlet(np.ones(3), m.n_states), gamma) for _ in range(n_policies)])


def family_weighting_variants(family: Family, options: SimulatorOptions = DEFAULT_OPTIONS,
                              reward: RewardFunction = DEFAULT_REWARD, gamma: float = GAMMA) -> pd.DataFrame:
    """Best and worst world of a family closed under symmetry, under other readings of "the family".

    Rows: every world counted once (the paper's definition, the default), each
    rotation class counted once, each symmetry class counted once, and
    optimal actions compared by value iteration's own Q (``ties="value-iteration"``).
    Columns: ``variant``, ``utility_max``, ``best_states``, ``utility_min``, ``worst_states``.
    """
    worlds = list(family.worlds)
    rotation = classes(worlds, range(4))
    _, rep, weight = np.unique(rotation, return_index=True, return_counts=True)
    R = observe([worlds[i] for i in rep], options, reward)
    _, trained = np.unique(classes([worlds[i] for i in rep]), return_index=True)
    sub = R.subset(trained)
    rows = []
    for ties in ("exact", "value-iteration"):
        policies = batch.extend(batch.random_optimal_policies(batch.union(sub), gamma, ties=ties), sub)
        U = batch.cross_utilities(policies, R, gamma)
        per_class = np.zeros(rep.size)
        per_class[trained] = 1.0
        weightings = {"every world once": weight, "each rotation class once": np.ones(rep.size),
                      "each symmetry class once": per_class}
        for name, wt in weightings.items():
            if ties != "exact" and name != "every world once":
                continue
            u = U @ wt / wt.sum()
            hi, lo = np.argmax(u), np.argmin(u)
            rows.append({"variant": name + ("" if ties == "exact" else ", ties by value iteration"),
                         "utility_max": u[hi], "best_states": int(sub.n_states[hi]),
                         "utility_min": u[lo], "worst_states": int(sub.n_states[lo])})
    return pd.DataFrame(rows)


# --- Chapter summaries: the numbers and verdicts the pages glue ------------------------------------

def pose_reading(world: World, pose: int, sensor_range: int = 5) -> tuple[int, ...]:
    """The four sensor readings (forward, left, right, back) of the robot at ``pose`` in ``world``."""
    from .blockworld import occupancies, sensor_readings
    return tuple(int(x) for x in sensor_readings(occupancies([world]), sensor_range)[0, pose])


def reading_of(state: int, sensor_range: int = 5) -> tuple[int, ...]:
    """The reading a state number stands for."""
    return tuple(int(x) for x in decode(state, sensor_range))


def reward_shares(world: World, options: SimulatorOptions = DEFAULT_OPTIONS,
                  reward: RewardFunction = DEFAULT_REWARD) -> dict:
    """The shares of the (pose, action) pairs of ``world`` that earn +1 and -1: ``share_plus``, ``share_minus``."""
    obs = observe([world], options, reward)
    r = obs.reward[0][obs.pose_state[0] >= 0]
    return {"share_plus": float(np.mean(r == 1)), "share_minus": float(np.mean(r == -1))}


def random_policies_summary(utilities: np.ndarray, optimal: float, gamma: float = GAMMA) -> dict:
    """How random stochastic policies' utilities compare with the optimal utility and the bound 1/(1-γ).

    ``best_vs_optimal`` is "below" (or "not below") V(π*); ``within_bound`` says whether every one
    lies within ±1/(1-γ).
    """
    u = np.asarray(utilities, float)
    bound = 1 / (1 - gamma)
    return {"n_policies": int(u.size), "best_random_policy": float(u.max()), "bound": bound,
            "best_vs_optimal": "below" if u.max() <= optimal + 1e-9 else "not below",
            "within_bound": "every one lies within" if np.all(np.abs(u) <= bound) else "not every one lies within"}


# The columns of example_tables' tables, as the scorecard's keys name them ("table1_B2_pi1", ...)
EXAMPLE_COLUMNS = {"table1": {"pi_1*": "pi1", "pi_i*": "own", "pi_i^rand": "rand"},
                   "table2": {"pi_1^rand*": "pi1", "pi_i*": "own", "pi_i^rand": "rand"},
                   "example3": {"pi_2*": "pi2", "pi_0*": "pi0", "pi_i^rand": "rand"}}
# What the paper says of Example 3 ("the optimal policy for B2 remains optimal in B0, but not viceversa")
# and of Table (2) against Table (1) ("performs better in B3 and slightly worse in B2"): the sign of the change.
PAPER_EXAMPLE3 = {"b2_optimal_in_b0": True, "b0_optimal_in_b2": False}
PAPER_TABLE2_CHANGE = {"B2": -1, "B3": 1}


def example_results(tables: dict, name: str) -> dict:
    """Every cell of ``tables[name]`` (from :func:`example_tables`) by its scorecard key, e.g. ``table1_B2_pi1``."""
    columns = EXAMPLE_COLUMNS[name]
    return {f"{name}_{world}_{columns[c]}": float(v) for world, row in tables[name].iterrows()
            for c, v in row.items()}


def unknown_shares(worlds: dict, table1: pd.DataFrame, options: SimulatorOptions = DEFAULT_OPTIONS,
                   reward: RewardFunction = DEFAULT_REWARD) -> dict:
    """For B2 and B3: the share of their states unknown to B1 (``unknown_b2``) and the share of their optimal
    utility that B1's extended optimal policy keeps (``share_b2``)."""
    known = set(realize(worlds["B1"], options, reward).states.tolist())
    out = {}
    for name in ("B2", "B3"):
        states = realize(worlds[name], options, reward).states
        out[f"unknown_{name.lower()}"] = float(np.mean([s not in known for s in states]))
        out[f"share_{name.lower()}"] = float(table1.loc[name, "pi_1*"] / table1.loc[name, "pi_i*"])
    return out


def example3_claims(tables: dict) -> dict:
    """Example 3's two claims, ours: ``b2_in_b0`` and ``b0_in_b2`` ("yes"/"no"), and ``claims_agreement``."""
    ours = {k: tables[k] for k in PAPER_EXAMPLE3}
    same = ours == PAPER_EXAMPLE3
    return {"b2_in_b0": "yes" if ours["b2_optimal_in_b0"] else "no",
            "b0_in_b2": "yes" if ours["b0_optimal_in_b2"] else "no",
            "claims_agreement": "as the paper finds" if same else "unlike the paper, which finds yes and no"}


def table2_changes(tables: dict) -> dict:
    """π1^rand* against π1* in B2 and B3 (``diff_b2``, ``diff_b3``) and whether the signs are the paper's."""
    diff = tables["table2"]["pi_1^rand*"] - tables["table1"]["pi_1*"]
    same = all(np.sign(diff[w]) == s for w, s in PAPER_TABLE2_CHANGE.items())
    return {"diff_b2": float(diff["B2"]), "diff_b3": float(diff["B3"]),
            "diff_agreement": "the same signs as the paper's" if same else "not the signs of the paper's"}


def comparison_summary(table: pd.DataFrame) -> dict:
    """:func:`policy_comparison` in a few numbers: worlds, mean gain of π^rand* over π*, share better, mean |A*|."""
    gain = table.random_optimal - table.deterministic
    return {"n_worlds": len(table), "mean_gain": float(gain.mean()), "share_better": float(np.mean(gain > 1e-9)),
            "mean_optimal_actions": float(table.optimal_actions.mean())}

# --- Helpers of the chapters' tables -------------------------------------------------------------

def board(table: pd.DataFrame, column: str) -> np.ndarray:
    """A one-block table's ``column`` on the 8x8 board: entry ``[r, c]`` is the world with its block at (r, c)."""
    if any(len(b) != 1 for b in table.blocks):
        raise ValueError("board needs one-block worlds")
    values = np.full((SIZE, SIZE), np.nan)
    rows, cols = zip(*(b[0] for b in table.blocks))
    values[list(rows), list(cols)] = table[column].to_numpy()
    return values


def best_worlds(table: pd.DataFrame, decimals: int = 3) -> pd.DataFrame:
    """The rows of a :func:`rank` table whose utility equals the highest at ``decimals`` places."""
    rounded = table.utility.round(decimals)
    return table[rounded == rounded.max()]


def peak_summary(table: pd.DataFrame, paper_peak: int, window: int) -> dict:
    """Where :func:`how_many_blocks` peaks, on average and run by run.

    ``peak_blocks``: the block count of the highest mean utility (``peak_utility``);
    ``one_block_utility`` and ``max_blocks_utility``: the mean at the first and last count;
    ``share_near_paper``: the share of runs peaking within ``window`` blocks of ``paper_peak``
    (``window_low`` to ``window_high``);
    ``share_at_paper``: peaking at ``paper_peak`` itself; ``rise_and_fall``: whether the mean peaks
    strictly between the first and the last count.
    """
    if window < 0:
        raise ValueError(f"window must be >= 0, got {window}")
    mean = table.groupby("n_blocks").utility.mean()
    peaks = run_peaks(table)
    peak = mean_peak(table)
    return {"peak_blocks": peak, "peak_utility": float(mean.max()),
            "one_block_utility": float(mean.iloc[0]), "max_blocks_utility": float(mean.iloc[-1]),
            "window_low": int(max(paper_peak - window, mean.index[0])), "window_high": int(paper_peak + window),
            "share_near_paper": float(np.mean(np.abs(peaks - paper_peak) <= window)),
            "share_at_paper": float(np.mean(peaks == paper_peak)),
            "rise_and_fall": bool(mean.index[0] < peak < mean.index[-1])}


def peak_phrases(summary: dict, paper_peak: int, runs: int) -> dict:
    """The verdicts of the how-many-blocks chapter on a :func:`peak_summary`, as phrases.

    ``note`` explains, for the scorecard, a mean peak other than the paper's (None when they agree).
    """
    peak = summary["peak_blocks"]
    note = None if peak == paper_peak else (
        f"the mean over {runs} runs peaks at {peak} blocks; single runs peak at {paper_peak} in "
        f"{summary['share_at_paper']:.0%} of them and at {summary['window_low']} to {summary['window_high']} "
        f"in {summary['share_near_paper']:.0%}")
    return {"peak_verdict": "matches the paper's" if peak == paper_peak else "differs from the paper's",
            "runs_verdict": "could not have settled" if summary["share_at_paper"] < 1 else "would have found",
            "shape_verdict": "holds on average" if summary["rise_and_fall"]
            else "does not hold on average: the mean peaks at an end of the range", "note": note}


def mean_peak(table: pd.DataFrame) -> int:
    """The block count at which the mean utility over the runs of :func:`how_many_blocks` is highest."""
    return int(table.groupby("n_blocks").utility.mean().idxmax())


def run_peaks(table: pd.DataFrame) -> np.ndarray:
    """The block count at which each run of :func:`how_many_blocks` peaks, in run order."""
    return table.loc[table.groupby("run").utility.idxmax()].n_blocks.to_numpy()


def peak_counts(table: pd.DataFrame) -> pd.DataFrame:
    """How many runs of :func:`how_many_blocks` peak at each block count."""
    peaks = pd.Series(run_peaks(table))
    return peaks.value_counts().sort_index().rename_axis("peak at n blocks").reset_index(name="runs")


def fingerprint(family: Family, options: SimulatorOptions = DEFAULT_OPTIONS, reward: RewardFunction = DEFAULT_REWARD,
                ties: str = "exact", gamma: float = GAMMA) -> str:
    """A hash of everything :func:`rank` computes its numbers from: equal hashes rank the family identically.

    That is the realizations it evaluates in, the random optimal policies it
    trains and γ, so settings that differ only where they coincide (for example
    two estimates of P that give the same P) share a fingerprint.
    """
    p = batch.plan(family.worlds, family.closed_under_symmetry)
    realizations = _evaluated(family, options, reward)
    policies = batch.train(realizations.subset(p.trained), gamma, ties)
    digest = hashlib.sha256(f"{family.name} {float(gamma)!r}".encode())
    for part in (realizations.offsets, realizations.states, realizations.pose_state, realizations.successor_state,
                 realizations.weight, realizations.reward, policies):
        digest.update(np.ascontiguousarray(part).tobytes())
    return digest.hexdigest()


@lru_cache(maxsize=2)  # consecutive calls differ in the tie rule only
def _evaluated(family: Family, options: SimulatorOptions, reward: RewardFunction):
    p = batch.plan(family.worlds, family.closed_under_symmetry)
    return observe([family.worlds[i] for i in p.evaluated], options, reward)


def with_cells(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with its ``blocks`` written as text, ``"ROW,COL ROW,COL"``, for CSV and display."""
    return table.assign(blocks=table.blocks.map(lambda b: " ".join(f"{r},{c}" for r, c in b)))


def symmetry_check(family: Family, table: pd.DataFrame, options: SimulatorOptions = DEFAULT_OPTIONS,
                   reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA,
                   decimals: int = 3) -> dict:
    """A :func:`rank` table against the symmetry of the square and against the reference path.

    ``n_values``: distinct utilities at ``decimals`` places; ``n_classes``: classes of the
    family's worlds under the symmetry of the square; ``symmetry_error``: the largest
    difference from computing every world on its own (:mod:`robo.generalization`).
    """
    from .generalization import generalization_utilities
    own = generalization_utilities(observe(family.worlds, options, reward), gamma, ties=ties)
    by_world = table.sort_values("world").utility.to_numpy()
    return {"n_values": int(table.utility.round(decimals).nunique()), "n_classes": int(classes(family.worlds).max() + 1),
            "symmetry_error": float(np.abs(own - by_world).max())}


def one_block_phrases(table: pd.DataFrame, check: dict) -> dict:
    """The verdicts of the one-block chapter on its :func:`rank` table and :func:`symmetry_check`."""
    best = best_worlds(table)
    orbits = int(np.unique(classes([World(b) for b in best.blocks])).size)
    most = table.n_states.max()
    return {"best_orbits": "the orbit of one cell" if orbits == 1 else f"{orbits} orbits of cells",
            "most_states_verdict": "make the best world" if (best.n_states == most).any() else "do not make the best world",
            "values_verdict": "one per class" if check["n_values"] == check["n_classes"]
            else f"against {check['n_classes']} classes"}


def extremes(table: pd.DataFrame) -> dict:
    """The best and the worst world of a :func:`rank` table, and its range of |S_E|, under the results' keys."""
    best, worst = table.iloc[0], table.iloc[-1]
    return {"utility_max": float(best.utility), "utility_min": float(worst.utility),
            "best_states": int(best.n_states), "worst_states": int(worst.n_states),
            "states_min": int(table.n_states.min()), "states_max": int(table.n_states.max())}


def closest(values, target: float) -> float:
    """The value nearest ``target``."""
    values = np.asarray(values, float)
    return float(values[np.abs(values - target).argmin()])


def subgroup_verdict(counts: pd.DataFrame, published: int) -> str:
    """Which subgroups of the symmetry of the square (rows of :func:`symmetry_counts`) leave ``published`` classes."""
    hits = [name for name in SUBGROUPS if int(counts.set_index("reduction").classes[name]) == int(published)]
    if not hits:
        return f"no subgroup of it gives {published}"
    return f"the subgroup{'s' if len(hits) > 1 else ''} {', '.join(hits)} give{'' if len(hits) > 1 else 's'} {published}"
