"""The numbers and verdicts the book's chapters glue, computed from the results of :mod:`robo.experiments`.

Each turns an experiment's table (or a world) into the numbers, phrases and
small tables a page shows, so the prose stays true under parameter overrides.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .blockworld import SIZE, SimulatorOptions, World, decode
from .experiments import DEFAULT_OPTIONS, DEFAULT_REWARD, SUBGROUPS
from .families import Family
from .mdp import GAMMA
from .realization import observe, realize
from .rewards import RewardFunction
from .symmetry import classes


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
