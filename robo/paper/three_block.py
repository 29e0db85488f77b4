"""The recorded full three-block run (``robo/data/three_block_full_run.json``) and Sect. 9.1's trend over it."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from robo import paths
from robo.blockworld.families import parse_family
from robo.blockworld.rewards import RewardFunction
from robo.blockworld.simulator import SimulatorOptions, World
from robo.formalism.mdp import GAMMA
from robo.paper.experiments import DEFAULT_OPTIONS, DEFAULT_REWARD, best_over, by_blocks


def three_block_record() -> dict:
    """The recorded full three-block run, ``robo/data/three_block_full_run.json`` (its keys are documented there)."""
    import json
    return json.loads(paths.data("three_block_full_run.json").read_text())


def recorded_trend(sources: Sequence[str] = ("one-block", "two-block"), options: SimulatorOptions = DEFAULT_OPTIONS,
                   reward: RewardFunction = DEFAULT_REWARD, ties: str = "exact", gamma: float = GAMMA) -> pd.DataFrame:
    """:func:`best_by_blocks` over the whole recorded family (every three-block world), in this process.

    The best world of each source family and the recorded run's best world
    (:func:`three_block_record`), each world's random optimal policy
    evaluated over the whole family, in chunks (:func:`robo.engine.batch.family_utilities`);
    the recorded world is evaluated again, not copied, so its ``utility``
    checks the record's. ``table.attrs``: ``seconds`` of wall time and
    ``recorded_utility``, the record's number.
    """
    import time
    start = time.perf_counter()
    record = three_block_record()
    family = parse_family(record["family"])
    top = World.parse(record["best"][0]["blocks"].split())
    out = by_blocks(best_over(family, sources, [(f"{family.name} (recorded best)", top)], options, reward, ties,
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
