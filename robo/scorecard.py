"""Every number the paper publishes, as data, and how ours compares.

Each entry names the chapter whose results file (``book/results/<stem>.json``)
holds our value, under which key. Entries that rest on a world whose figure is
lost (Fig. 2, Fig. 3) are ``not-reproducible`` unless the chapter says the
world it used is a reconstruction consistent with the paper (key
``<figure>_reconstructed`` true in the same results file). Any other number
missing from its chapter's results is an error, not a status. A row from a
chapter run with other parameters than its defaults says so in its note.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import paths

STATUSES = ("exact", "close", "differs", "not-reproducible")
SHOWN_DECIMALS = 3  # the scorecard page rounds reproduced values to this; book/scorecard.csv does not
FIG1_READING = (4, 2, 5, 0)  # the example reading of Fig. 1's caption
SECT_9_1 = {"max_blocks": 10, "worlds_per_count": 10}  # the setup of Sect. 9.1: one to ten blocks, ten worlds each


@dataclass(frozen=True)
class Published:
    section: str
    quantity: str
    value: float
    stem: str
    key: str
    decimals: int = 3
    needs: tuple[str, ...] = ()  # the lost worlds it rests on: "fig2" (Fig. 2), "B1".."B3" (Fig. 3)


def _table(section, stem, rows):
    return [Published(section, q, v, stem, k, 3, needs) for q, v, k, needs in rows]


PUBLISHED = (
    *_table("Ex. 1", "utility", [
        ("V(π_rand) in the Fig. 2 world", -4.712, "fig2_random", ("fig2",)),
        ("V(π*) in the Fig. 2 world", 18.511, "fig2_optimal", ("fig2",))]),
    *_table("Ex. 2, Table (1)", "extension", [
        ("π1* in B1", 18.448, "table1_B1_pi1", ("B1",)), ("V(π1*) in B1", 18.448, "table1_B1_own", ("B1",)),
        ("V(π1_rand) in B1", -6.060, "table1_B1_rand", ("B1",)),
        ("π1* in B2", 15.190, "table1_B2_pi1", ("B1", "B2")), ("V(π2*) in B2", 18.877, "table1_B2_own", ("B2",)),
        ("V(π2_rand) in B2", -4.873, "table1_B2_rand", ("B2",)),
        ("π1* in B3", 3.081, "table1_B3_pi1", ("B1", "B3")), ("V(π3*) in B3", 18.951, "table1_B3_own", ("B3",)),
        ("V(π3_rand) in B3", -3.678, "table1_B3_rand", ("B3",))]),
    *_table("Ex. 3", "extension", [
        ("π2* in B2", 18.877, "example3_B2_pi2", ("B2",)), ("π0* in B2", 9.360, "example3_B2_pi0", ("B2",)),
        ("V(π2_rand) in B2", -4.873, "example3_B2_rand", ("B2",)), ("π2* in B0", 19.264, "example3_B0_pi2", ("B2",)),
        ("π0* in B0 (empty world)", 19.264, "example3_B0_pi0", ()),
        ("V(π0_rand) in B0 (empty world)", -4.473, "example3_B0_rand", ())]),
    *_table("Ex. 4, Table (2)", "optimal-actions", [
        ("π1^rand* in B1", 18.448, "table2_B1_pi1", ("B1",)), ("V(π1*) in B1", 18.448, "table2_B1_own", ("B1",)),
        ("V(π1_rand) in B1", -6.060, "table2_B1_rand", ("B1",)),
        ("π1^rand* in B2", 15.166, "table2_B2_pi1", ("B1", "B2")), ("V(π2*) in B2", 18.877, "table2_B2_own", ("B2",)),
        ("V(π2_rand) in B2", -4.873, "table2_B2_rand", ("B2",)),
        ("π1^rand* in B3", 3.202, "table2_B3_pi1", ("B1", "B3")), ("V(π3*) in B3", 18.951, "table2_B3_own", ("B3",)),
        ("V(π3_rand) in B3", -3.678, "table2_B3_rand", ("B3",))]),
    Published("9.1", "blocks at which the mean utility peaks", 3, "how-many-blocks", "peak_blocks", 0),
    Published("9.2", "number of one-block worlds", 64, "one-block", "n_worlds", 0),
    Published("9.2", "lowest utility", 13.584, "one-block", "utility_min"),
    Published("9.2", "highest utility", 14.873, "one-block", "utility_max"),
    Published("9.2", "number of best worlds", 8, "one-block", "n_best", 0),
    Published("9.2", "fewest states", 65, "one-block", "states_min", 0),
    Published("9.2", "most states", 104, "one-block", "states_max", 0),
    Published("9.2", "states of the best world", 100, "one-block", "best_states", 0),
    Published("9.3", "number of two-block worlds", 2016, "two-block", "n_worlds", 0),
    Published("9.3", "worlds left using symmetries", 632, "two-block", "symmetry_classes", 0),
    Published("9.3", "utility of the best world", 11.195, "two-block", "utility_max"),
    Published("9.3", "utility of the worst world", 3.404, "two-block", "utility_min"),
    Published("9.3", "fewest states", 51, "two-block", "states_min", 0),
    Published("9.3", "most states", 143, "two-block", "states_max", 0),
    Published("9.3", "states of the best world", 126, "two-block", "best_states", 0),
    Published("9.3", "states of the worst world", 60, "two-block", "worst_states", 0),
)

FIGURE_OF = {"fig2": "Fig. 2", "B1": "Fig. 3", "B2": "Fig. 3", "B3": "Fig. 3"}


def load_results() -> dict:
    """Every chapter's results file, by stem."""
    out = {}
    for path in sorted(paths.results().glob("*.json")):
        out[path.stem] = json.loads(path.read_text())
    return out


def status(published: float, reproduced, decimals: int, close: float) -> str:
    if reproduced is None or (isinstance(reproduced, float) and np.isnan(reproduced)):
        return "not-reproducible"
    if round(float(reproduced), decimals) == round(published, decimals):
        return "exact"
    if abs(reproduced - published) <= close * abs(published):
        return "close"
    return "differs"


def published(key: str) -> Published:
    """The published number the scorecard files under ``key``."""
    for p in PUBLISHED:
        if p.key == key:
            return p
    raise ValueError(f"no published number has key {key!r}")


def join_and(words) -> str:
    """``['a', 'b', 'c']`` -> ``'a, b and c'``."""
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def agreement(values: dict, keys=None) -> str:
    """A verdict for prose: whether ``values`` (by scorecard key) equal the paper's at the printed precision.

    ``keys`` picks and orders the values to judge (default: all). Uses :func:`status`, as the scorecard does.
    """
    pubs = [published(k) for k in (values if keys is None else keys)]
    printed = join_and(f"{p.value:.{p.decimals}f}" for p in pubs)
    off = [p for p in pubs if status(p.value, values[p.key], p.decimals, 0.0) != "exact"]
    if not off:
        return f"equal at the printed precision to the paper's {printed}"
    gaps = "; ".join(f"{p.quantity} is off by {abs(values[p.key] - p.value):.{p.decimals}f}" for p in off)
    return f"not equal at the printed precision to the paper's {printed} ({gaps})"


def lost_worlds(p: Published, chapter: dict) -> list[str]:
    """The lost worlds ``p`` rests on that the chapter did not use a reconstruction of."""
    return [w for w in p.needs if not chapter.get(f"{w}_reconstructed", False)]


def _chapter_results(results: dict, stem: str) -> dict:
    if stem not in results:
        raise ValueError(f"scorecard: chapter {stem} has no results file; run `robo reproduce --only {stem}`")
    return results[stem]


def non_default_runs(results: dict) -> dict:
    """For each chapter of the scorecard run with other parameters than its defaults, a note such as
    ``"run with gamma=0.9 (default 0.95)"``, by stem."""
    from .chapters import chapter as chapter_spec
    out = {}
    for stem in dict.fromkeys(p.stem for p in PUBLISHED):
        recorded = _chapter_results(results, stem).get("parameters")
        if recorded is None:
            raise ValueError(f"scorecard: chapter {stem}'s results file records no parameters")
        changed = [f"{q.name}={recorded[q.name]} (default {q.default})" for q in chapter_spec(stem).parameters
                   if q.name in recorded and recorded[q.name] != q.check(q.default)]
        if changed:
            out[stem] = "run with " + ", ".join(changed)
    return out


def scorecard(results: dict | None = None, close: float = 0.01) -> pd.DataFrame:
    """One row per published number: section, quantity, published, reproduced, abs_diff, status, note.

    A chapter explains a difference in its results file, under ``notes`` by key,
    and says which lost worlds it used reconstructions of (``<world>_reconstructed``).
    A number resting on a lost world that was not reconstructed is
    ``not-reproducible``, whatever value the chapter computed for it; any other
    number a chapter did not record is an error (ValueError), as is a missing
    results file. A row from a chapter run with non-default parameters says so in its note.
    """
    results = load_results() if results is None else results
    runs = non_default_runs(results)
    rows = []
    for p in PUBLISHED:
        chapter = _chapter_results(results, p.stem)
        value = chapter.get(p.key)
        missing = lost_worlds(p, chapter)
        notes = [runs.get(p.stem, ""), chapter.get("notes", {}).get(p.key, "")]
        if missing:
            lost = ", ".join(f"{w} ({FIGURE_OF[w]})" for w in missing)
            value = None
            notes.insert(1, f"needs the lost world {lost}, not reconstructed")
        elif value is None:
            raise ValueError(f"scorecard: chapter {p.stem} recorded no result {p.key!r}; "
                             f"run `robo reproduce --only {p.stem}`")
        elif p.needs:
            notes.insert(1, "with a reconstruction of the lost world consistent with the paper")
        rows.append({"section": p.section, "quantity": p.quantity, "published": p.value,
                     "reproduced": np.nan if value is None else float(value),
                     "abs_diff": np.nan if value is None else abs(float(value) - p.value),
                     "status": status(p.value, value, p.decimals, close), "note": "; ".join(n for n in notes if n)})
    return pd.DataFrame(rows)


def stand_ins(results: dict | None = None) -> dict:
    """The rows ``not-reproducible`` for a lost world although the chapter computed a value with a world in
    its place: the value by key (the note shows it)."""
    results = load_results() if results is None else results
    out = {}
    for p in PUBLISHED:
        chapter = _chapter_results(results, p.stem)
        if lost_worlds(p, chapter) and isinstance(chapter.get(p.key), (int, float)):
            out[p.key] = chapter[p.key]
    return out


def summary(table: pd.DataFrame, results: dict | None = None) -> dict:
    """What the scorecard page glues: the totals by status, and sentences on non-default runs and stand-ins."""
    results = load_results() if results is None else results
    out = {"n_numbers": len(table)}
    for s, count in zip(STATUSES, totals(table)["count"]):
        out[f"n_{s.replace('-', '_')}"] = count
    runs = non_default_runs(results)
    n_runs = sum(p.stem in runs for p in PUBLISHED)
    out["n_non_default"] = n_runs
    out["non_default"] = ("Every row comes from a chapter run with its default parameters." if not runs else
                          f"{n_runs} of the rows come from chapters run with other parameters than their defaults, "
                          f"and their notes say so: " + "; ".join(f"{k}, {v}" for k, v in runs.items()) + ".")
    held = stand_ins(results)
    worlds = sorted({w for p in PUBLISHED if p.key in held for w in lost_worlds(p, results[p.stem])})
    out["n_stand_in"] = len(held)
    out["stand_in"] = ("No row rests on a lost world that was not reconstructed." if not held else
                       f"{len(held)} rows rest on {join_and(f'{w} ({FIGURE_OF[w]})' for w in worlds)}, not reconstructed: "
                       "they stay not-reproducible, and each one's note gives the value computed with the world used "
                       "in its place (by default the closest candidate the search found; the recovered-figures "
                       "chapter shows its residuals and the search's budget).")
    return out


def totals(table: pd.DataFrame) -> pd.DataFrame:
    """Counts by status, in the order exact, close, differs, not-reproducible."""
    counts = table.status.value_counts()
    return pd.DataFrame({"status": STATUSES, "count": [int(counts.get(s, 0)) for s in STATUSES]})
