"""The benchmarks' results as tables and a plot, for the book's Performance page.

``python -m benchmarks`` (``make benchmark``) writes one CSV per benchmark and
``machine.json`` to ``benchmarks/results/``; :func:`load_results` reads them
back and :func:`plot_scaling` draws the scaling benchmark.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

RESULTS = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
TABLES = ("two_block", "two_block_symmetry", "value_iteration", "evaluation", "scaling", "memory")
STAGES = ("build", "solve", "cross-evaluation")


def load_results(directory: str | Path = RESULTS) -> tuple[dict[str, pd.DataFrame], dict]:
    """``({name: table}, machine)`` for every benchmark table present in ``directory``."""
    directory = Path(directory)
    tables = {name: pd.read_csv(directory / f"{name}.csv") for name in TABLES if (directory / f"{name}.csv").exists()}
    machine_file = directory / "machine.json"
    return tables, json.loads(machine_file.read_text()) if machine_file.exists() else {}


def plot_scaling(table: pd.DataFrame, ax=None):
    """Seconds per stage against the number of (policy, world) pairs, log-log; returns the Axes.

    ``table`` is the scaling benchmark: columns ``family``, ``pairs``, ``stage``, ``seconds``.
    """
    missing = {"family", "pairs", "stage", "seconds"} - set(table.columns)
    if missing:
        raise ValueError(f"the scaling table lacks columns {sorted(missing)}")
    if ax is None:
        import matplotlib.pyplot as plt
        _, ax = plt.subplots(figsize=(6, 4))
    for stage in STAGES:
        rows = table[table["stage"] == stage].sort_values("pairs")
        ax.plot(rows["pairs"], rows["seconds"], marker="o", label=stage)
    cross = table[table["stage"] == "cross-evaluation"].sort_values("pairs")
    for row in cross.itertuples():
        ax.annotate(row.family, (row.pairs, row.seconds), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("(policy, world) pairs evaluated")
    ax.set_ylabel("seconds (median)")
    ax.legend(title="stage", fontsize=8)
    ax.grid(True, which="major", alpha=0.3)
    return ax


def median_deviations(family) -> float:
    """The median k over the (policy, world) pairs of ``family``'s experiment: the size of the low-rank systems.

    k is the number of a world's states where a trained policy's row differs
    from the world's reference row (see :mod:`robo.batch`).
    """
    import numpy as np
    from . import batch
    from .realization import observe
    p = batch.plan(family.worlds, family.closed_under_symmetry)
    realizations = observe([family.worlds[i] for i in p.evaluated])
    rows, ids = batch.distinct_rows(batch.train(realizations.subset(p.trained)))
    counts = []
    for w in range(len(realizations)):
        held = ids[:, realizations.local_states(w)]
        counts.append((held != batch._mode(held, rows.shape[0])[None, :]).sum(1))
    return float(np.median(np.concatenate(counts)))
