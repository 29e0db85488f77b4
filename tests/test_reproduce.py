"""Which chapters `robo reproduce` runs, and with which parameters."""
import json

import pytest

from robo.book.chapters import CHAPTERS
from robo.book.reproduce import plan

STEMS = [c.stem for c in CHAPTERS]


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBO_ROOT", str(tmp_path))
    (tmp_path / "book" / "results").mkdir(parents=True)
    return tmp_path


def results_for(root, stems):
    for stem in stems:
        (root / "book" / "results" / f"{stem}.json").write_text(json.dumps({"parameters": {}}))


def test_everything_runs_by_default_with_the_overrides_where_declared(root):
    steps = dict(plan(overrides={"gamma": "0.9"}))
    assert list(steps) == STEMS
    assert steps["one-block"] == {"gamma": 0.9} and steps["intro"] == {}


def test_only_runs_the_chosen_chapter_then_the_pages_that_read_every_result(root):
    results_for(root, STEMS)
    assert plan(only=["one-block"], overrides={"gamma": "0.9"}) == [
        ("one-block", {"gamma": 0.9}), ("scorecard", {}), ("intro", {}), ("build", {})]


def test_chapters_without_results_run_too_with_their_defaults(root):
    results_for(root, [s for s in STEMS if s != "two-block"])
    steps = plan(only=["one-block"], overrides={"gamma": "0.9"})
    assert [s for s, _ in steps] == ["one-block", "two-block", "scorecard", "intro", "build"]
    assert dict(steps)["two-block"] == {}


def test_the_build_page_runs_after_every_chapter_it_reports_on(root):
    results_for(root, STEMS)
    for only in (None, ["build"], ["one-block", "build"], ["intro"]):
        steps = [s for s, _ in plan(only=only)]
        assert steps[-1] == "build" and steps.index("intro") > steps.index("scorecard")
    assert STEMS[-1] == "build", "declared last, so that every plan sorted by the declarations ends with it"


def test_bad_input_is_refused_before_anything_runs(root):
    with pytest.raises(ValueError, match="no chosen chapter declares parameter 'nope'"):
        plan(only=["one-block"], overrides={"nope": "1"})
    with pytest.raises(ValueError):
        plan(only=["no-such-chapter"])
