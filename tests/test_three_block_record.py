"""The recorded full three-block run and Sect. 9.1's trend over a whole family."""
import pandas as pd
import pytest

from robo.blockworld.families import parse_family
from robo.blockworld.simulator import World
from robo.book.chapters import chapter
from robo.paper import experiments, three_block


def test_the_record_names_its_family_settings_and_machine():
    record = three_block.three_block_record()
    assert len(parse_family(record["family"])) == record["n_worlds"]
    assert record["cpus"] >= 1 and record["best"][0]["rank"] == 1
    defaults = chapter("three-block").defaults
    assert three_block.matches_record(record, defaults)
    assert not three_block.matches_record(record, {**defaults, "gamma": 0.9})


def test_best_over_evaluates_each_world_over_the_family():
    family = parse_family("random:3:12:4")
    extra = World(((1, 1), (4, 6), (6, 2)))
    rows = experiments.best_over(family, ("one-block",), [("extra", extra)], experiments.DEFAULT_OPTIONS,
                                  experiments.DEFAULT_REWARD, "exact", 0.95)
    best_one = World(experiments.rank(parse_family("one-block")).iloc[0].blocks)
    assert [r["source"] for r in rows] == ["one-block", "extra"]
    assert rows[0]["blocks"] == best_one.blocks and rows[1]["blocks"] == extra.blocks
    for row, world in zip(rows, (best_one, extra)):
        assert row["utility"] == pytest.approx(experiments.generalize(world, family), abs=1e-12)


def test_trend_verdict_and_notes_follow_the_numbers():
    rising = pd.DataFrame({"utility": [7.2, 7.8, 8.1]})
    assert three_block.trend_verdict(rising).startswith("More blocks train better")
    assert three_block.trend_verdict(rising.assign(utility=[7.2, 8.2, 8.1])).startswith("The order is not monotone")
    record = three_block.three_block_record()
    trend = rising.copy()
    trend.attrs["recorded_utility"] = 8.1004
    notes = three_block.recorded_trend_notes(trend, record, chapter("three-block").defaults)
    assert notes["check"].endswith("8.100, as recorded.") and notes["settings"] == ""
    trend.attrs["recorded_utility"] = 8.2
    notes = three_block.recorded_trend_notes(trend, record, {**chapter("three-block").defaults, "far": 2})
    assert notes["check"].endswith("where the record has 8.200.") and "differ" in notes["settings"]
