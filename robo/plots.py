"""Figures: each function takes an ``ax`` (created when None) and returns it."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from .blockworld import DIRECTIONS, HEADINGS, N_HEADINGS, SENSOR_TURNS, SENSORS, SIZE, World, occupancies, sensor_readings


def _axes(ax, size=(4, 4)):
    if ax is None:
        _, ax = plt.subplots(figsize=size)
    return ax


def draw_world(world: World, ax=None, pose: int | None = None, sensors: bool = False, sensor_range: int = 5,
               title: str | None = None):
    """The 10x10 world: wall ring and blocks dark, free cells light; the robot as an arrow.

    With ``sensors``, each sensor's ray is drawn and labelled with its reading.
    """
    ax = _axes(ax)
    grid = np.pad(world.occupancy, 1, constant_values=True).astype(int)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = 2
    ax.imshow(grid, cmap=ListedColormap(["#f4f1ea", "#3b6ea5", "#555555"]), vmin=0, vmax=2)
    ax.set_xticks(np.arange(-0.5, SIZE + 2, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, SIZE + 2, 1), minor=True)
    ax.grid(which="minor", color="white", linewidth=0.6)
    ax.set_xticks(range(1, SIZE + 1), [str(c) for c in range(SIZE)], fontsize=7)
    ax.set_yticks(range(1, SIZE + 1), [str(r) for r in range(SIZE)], fontsize=7)
    ax.tick_params(which="both", length=0)
    if pose is not None:
        cell, heading = divmod(int(pose), N_HEADINGS)
        r, c = divmod(cell, SIZE)
        dr, dc = DIRECTIONS[heading]
        ax.annotate("", xy=(c + 1 + 0.4 * dc, r + 1 + 0.4 * dr), xytext=(c + 1 - 0.4 * dc, r + 1 - 0.4 * dr),
                    arrowprops=dict(arrowstyle="-|>", color="#c0392b", lw=2.5))
        if sensors:
            values = sensor_readings(occupancies([world]), sensor_range)[0, pose]
            for name, turn, value in zip(SENSORS, SENSOR_TURNS, values):
                d = (heading + turn) % N_HEADINGS
                sr, sc = DIRECTIONS[d]
                reach = sensor_range + 1 - value if value else sensor_range
                ax.plot([c + 1 + 0.45 * sc, c + 1 + (reach - 0.5) * sc], [r + 1 + 0.45 * sr, r + 1 + (reach - 0.5) * sr],
                        color="#e67e22", lw=1.5, ls="--")
                ax.text(c + 1 + 0.7 * sc + 0.25 * sr, r + 1 + 0.7 * sr - 0.25 * sc, f"{name[0]}={value}",
                        fontsize=7, color="#7f3b08", ha="center", va="center")
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def checkerboard(values: np.ndarray, ax=None, title: str | None = None, label: str | None = None,
                 fmt: str = "{:.3f}", cmap: str = "viridis", highlight=None):
    """An 8x8 board of values, one per cell (Figs. 5 and 6); ``highlight`` cells get a frame."""
    ax = _axes(ax, (4.6, 4))
    values = np.asarray(values, float).reshape(SIZE, SIZE)
    image = ax.imshow(values, cmap=cmap)
    for (r, c), v in np.ndenumerate(values):
        bright = (v - values.min()) > 0.6 * (values.max() - values.min() or 1)
        ax.text(c, r, fmt.format(v), ha="center", va="center", fontsize=6, color="black" if bright else "white")
    for r, c in (highlight or ()):
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="#c0392b", lw=2))
    ax.set_xticks(range(SIZE))
    ax.set_yticks(range(SIZE))
    ax.tick_params(labelsize=7)
    plt.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label=label)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


BAND = 0.95  # the confidence level of blocks_curve's band


def blocks_curve(table, ax=None):
    """Mean utility against the number of blocks: every run faint, the mean with its confidence band (Fig. 4).

    ``table`` has columns ``run``, ``n_blocks`` and ``utility`` (one row per run and count).
    """
    ax = _axes(ax, (6, 3.6))
    for _, run in table.groupby("run"):
        ax.plot(run.n_blocks, run.utility, color="0.7", lw=0.6, alpha=0.6)
    mean, low, high = confidence_band(table.groupby("n_blocks").utility)
    ax.fill_between(mean.index, low, high, color="#3b6ea5", alpha=0.3, label=f"{BAND:.0%} confidence band")
    ax.plot(mean.index, mean, color="#3b6ea5", marker="o", label="mean over runs")
    ax.set_xlabel("blocks in the training world")
    ax.set_ylabel("utility over the family")
    ax.set_xticks(mean.index)
    ax.legend(fontsize=8)
    return ax


def utility_vs_states(table, ax=None, highlight=None, title: str | None = None):
    """Generalization utility against |S_E|, one dot per world; ``highlight`` maps labels to row indices."""
    ax = _axes(ax, (6, 4))
    ax.scatter(table.n_states, table.utility, s=6, alpha=0.4, color="#3b6ea5")
    for label, rows in (highlight or {}).items():
        sub = table.loc[rows]
        ax.scatter(sub.n_states, sub.utility, s=40, label=label, edgecolor="black", zorder=3)
    ax.set_xlabel("number of states |S_E|")
    ax.set_ylabel("utility of its random optimal policy over the family")
    if highlight:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def matrix(values, ax=None, title: str | None = None, xlabel: str = "", ylabel: str = "", cmap: str = "Blues"):
    """A matrix as a heat map (for example one action's P(s'|a,s))."""
    ax = _axes(ax, (4.5, 4))
    image = ax.imshow(values, cmap=cmap, interpolation="nearest")
    plt.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


HEADING_NAMES = dict(zip(HEADINGS, ("north", "east", "south", "west")))


def transition_matrices(P, actions=("forward", "left", "right")):
    """One heat map of P(s' | a, s) per action, side by side; ``P`` has shape ``(A, n, n)``. Returns the Figure."""
    fig, axes = plt.subplots(1, len(actions), figsize=(4 * len(actions), 3.6))
    for a, ax in enumerate(np.atleast_1d(axes)):
        matrix(P[a], ax, title=f"P(s' | {actions[a]}, s)", xlabel="s'", ylabel="s")
    return fig


def utility_histogram(utilities, marks: dict | None = None, ax=None, label: str = "random stochastic policies"):
    """A histogram of utilities, with a vertical line at each of ``marks`` (label -> utility)."""
    ax = _axes(ax, (6, 3.2))
    ax.hist(utilities, bins=30, color="#3b6ea5", alpha=0.8, label=label)
    for (name, value), style in zip((marks or {}).items(), ({"color": "0.3", "ls": "--"}, {"color": "#c0392b"},
                                                             {"color": "#e67e22", "ls": ":"})):
        ax.axvline(value, label=name, **style)
    ax.set_xlabel("utility V(π)")
    ax.legend(fontsize=8)
    return ax


def policy_comparison(table, tie_rule: str, ax=None):
    """V_E of each world's random optimal policy against its deterministic one (``tie_rule``), with the diagonal."""
    ax = _axes(ax, (5, 4))
    ax.scatter(table.deterministic, table.random_optimal, s=12, color="#3b6ea5")
    values = np.concatenate([table.deterministic, table.random_optimal])
    ax.plot([values.min(), values.max()], [values.min(), values.max()], color="0.5", lw=0.8)
    ax.set_xlabel(f"V_E of a deterministic optimal policy (tie rule {tie_rule})")
    ax.set_ylabel("V_E of the random optimal policy")
    return ax


def tie_breaking(samples: dict, cross):
    """One histogram per number of the scores of random tie-breakings (key -> array), the printed value marked.

    ``cross`` names and prints each number: rows with ``key``, ``number`` and ``published``
    (:func:`robo.recovered.cross_table`). Returns the Figure.
    """
    rows = cross.set_index("key")
    fig, axes = plt.subplots(1, len(samples), figsize=(5 * len(samples), 3.2), squeeze=False)
    for ax, (key, scores) in zip(axes[0], samples.items()):
        spread = np.ptp(scores) > 1e-6  # else one bar: round-off alone cannot be split into 40 bins
        ax.hist(scores, bins=40 if spread else 1, color="#3b6ea5")
        ax.axvline(rows.loc[key, "published"], color="#c0392b", label="printed")
        ax.set_xlabel(f"{rows.loc[key, 'number']}, ties broken at random")
        ax.legend(fontsize=8)
    return fig


def confidence_band(groups, level: float = BAND):
    """``(mean, low, high)`` per group of a pandas ``SeriesGroupBy``: the mean and its ``level`` confidence
    interval, Student t with n - 1 degrees of freedom (NaN for a group of one)."""
    from scipy.stats import t
    if not 0 < level < 1:
        raise ValueError(f"level must be a number in (0, 1), got {level!r}")
    stats = groups.agg(["mean", "sem", "count"])
    half = stats["sem"] * t.ppf(0.5 + level / 2, stats["count"] - 1)
    return stats["mean"], stats["mean"] - half, stats["mean"] + half

FIG4_RUNS = 2  # Fig. 4 shows two runs


def blocks_figure(table, paper_runs: int = FIG4_RUNS):
    """:func:`blocks_curve` with the first ``paper_runs`` runs drawn dotted, as many as Fig. 4 shows."""
    fig, ax = plt.subplots(figsize=(7, 4))
    blocks_curve(table, ax)
    for run, rows in table[table.run < paper_runs].groupby("run"):
        ax.plot(rows.n_blocks, rows.utility, lw=1.5, ls=":", label=f"run {run}")
    ax.legend(fontsize=8)
    return fig


def best_and_worst(table):
    """The first and the last world of a ranking (Fig. 7), each titled with its utility and |S_E|."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 4))
    for ax, (label, row) in zip(axes, (("best", table.iloc[0]), ("worst", table.iloc[-1]))):
        draw_world(World(row.blocks), ax, title=f"{label}: {row.utility:.3f}, {row.n_states} states")
    return fig


def matches_histogram(matches, n_targets: int, ax=None):
    """How many combinations match each number of the ``n_targets`` published numbers."""
    ax = _axes(ax, (6, 3))
    counts = np.bincount(np.asarray(matches, int), minlength=n_targets + 1)
    ax.bar(np.arange(n_targets + 1), counts, color="#3b6ea5")
    ax.set_xlabel(f"published numbers matched (of {n_targets})")
    ax.set_ylabel("combinations")
    ax.set_xticks(range(n_targets + 1))
    return ax
