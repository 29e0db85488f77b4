"""The sentences of the book's pages that depend on a result, computed so they stay true under any parameters.

Each takes results of :mod:`robo.paper.experiments` or numbers of
:mod:`robo.paper.analysis` and returns the words a chapter glues.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from robo.blockworld.simulator import World
from robo.blockworld.symmetry import classes
from robo.formalism.mdp import GAMMA
from robo.paper.analysis import best_worlds
from robo.paper.experiments import SUBGROUPS
from robo.paper.published import EXAMPLE3_CLAIMS, TABLE2_CHANGE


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


def example3_claims(tables: dict) -> dict:
    """Example 3's two claims, ours: ``b2_in_b0`` and ``b0_in_b2`` ("yes"/"no"), and ``claims_agreement``."""
    ours = {k: tables[k] for k in EXAMPLE3_CLAIMS}
    same = ours == EXAMPLE3_CLAIMS
    return {"b2_in_b0": "yes" if ours["b2_optimal_in_b0"] else "no",
            "b0_in_b2": "yes" if ours["b0_optimal_in_b2"] else "no",
            "claims_agreement": "as the paper finds" if same else "unlike the paper, which finds yes and no"}


def table2_changes(tables: dict) -> dict:
    """π1^rand* against π1* in B2 and B3 (``diff_b2``, ``diff_b3``) and whether the signs are the paper's."""
    diff = tables["table2"]["pi_1^rand*"] - tables["table1"]["pi_1*"]
    same = all(np.sign(diff[w]) == s for w, s in TABLE2_CHANGE.items())
    return {"diff_b2": float(diff["B2"]), "diff_b3": float(diff["B3"]),
            "diff_agreement": "the same signs as the paper's" if same else "not the signs of the paper's"}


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


def one_block_phrases(table: pd.DataFrame, check: dict) -> dict:
    """The verdicts of the one-block chapter on its :func:`rank` table and :func:`symmetry_check`."""
    best = best_worlds(table)
    orbits = int(np.unique(classes([World(b) for b in best.blocks])).size)
    most = table.n_states.max()
    return {"best_orbits": "the orbit of one cell" if orbits == 1 else f"{orbits} orbits of cells",
            "most_states_verdict": ("make the best world" if (best.n_states == most).any()
                                    else "do not make the best world"),
            "values_verdict": "one per class" if check["n_values"] == check["n_classes"]
            else f"against {check['n_classes']} classes"}


def subgroup_verdict(counts: pd.DataFrame, published: int) -> str:
    """Which subgroups of the symmetry of the square (rows of :func:`symmetry_counts`) leave ``published`` classes."""
    hits = [name for name in SUBGROUPS if int(counts.set_index("reduction").classes[name]) == int(published)]
    if not hits:
        return f"no subgroup of it gives {published}"
    many = len(hits) > 1
    return f"the subgroup{'s' if many else ''} {', '.join(hits)} give{'' if many else 's'} {published}"


def survey_phrases(summary: dict) -> dict:
    """The explore chapter's verdict on a :func:`robo.paper.survey.summary`: ``two_over_one_verdict`` says
    whether the best two-block world's policy scores "above" (or "not above") the best one-block world over the
    one-block family."""
    above = summary["best_two_block_over_one_block"] > summary["best_one_block"]
    return {"two_over_one_verdict": "above" if above else "not above"}
