"""Which chapters `robo reproduce` runs, and with which parameters."""
import functools
import json

import pytest

from robo.book.chapters import CHAPTERS
from robo.book.reproduce import LAST, ChapterFailed, plan, schedule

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


def ran(stem, params, folder):
    """A stand-in for a chapter's execution: it records when it started and ended; ``rerun`` fails."""
    import time
    from pathlib import Path
    start = time.monotonic()
    time.sleep(0.3)
    (Path(folder) / f"{stem}.json").write_text(json.dumps([start, time.monotonic()]))
    if stem == "rerun":
        raise ChapterFailed("chapter rerun failed: RuntimeError: made to fail")


def test_chapters_run_side_by_side_after_what_they_read_and_the_timed_one_alone(tmp_path):
    steps = [(stem, {}) for stem in STEMS]
    reported = []
    schedule(steps, functools.partial(ran, folder=str(tmp_path)), lambda stem, e: reported.append((stem, e)), 2)
    assert sorted(stem for stem, _ in reported) == sorted(STEMS), "every chapter ran and was reported once"
    assert [stem for stem, e in reported if e is not None] == ["rerun"], "a failure is reported, the others run"
    when = {stem: json.loads((tmp_path / f"{stem}.json").read_text()) for stem in STEMS}
    for spec in CHAPTERS:
        for earlier in spec.after:
            assert when[spec.stem][0] >= when[earlier][1], f"{spec.stem} started before {earlier} ended"
    for stem in LAST:
        assert all(when[stem][0] >= when[s][1] for s in STEMS[:STEMS.index(stem)]), f"{stem} ran before the rest"
    alone = [c.stem for c in CHAPTERS if c.alone]
    assert alone, "the performance chapter times itself"
    def overlap(a, b):
        return a != b and when[a][0] < when[b][1] and when[b][0] < when[a][1]

    for stem in alone:
        assert not [s for s in STEMS if overlap(s, stem)], f"{stem} ran beside another chapter"
    assert [(a, b) for a in STEMS for b in STEMS if overlap(a, b)], "two chapters ran at once"
    read = {s for spec in CHAPTERS for s in spec.after}
    first = sorted(STEMS, key=lambda s: when[s][0])[:2]
    assert set(first) <= read, f"the chapters others read start first, not {first}"


def test_a_chapter_that_times_itself_only_while_a_parameter_is_on_runs_beside_others_with_it_off(tmp_path):
    from robo.book.chapters import chapter
    spec = chapter("performance")
    assert spec.runs_alone({}) and spec.runs_alone({"live": True}) and not spec.runs_alone({"live": False})
    assert not chapter("one-block").runs_alone({})
    steps = [("one-block", {}), ("performance", {"live": False}), ("two-block", {})]
    schedule(steps, functools.partial(ran, folder=str(tmp_path)), lambda stem, e: None, 2)
    when = {stem: json.loads((tmp_path / f"{stem}.json").read_text()) for stem, _ in steps}
    assert [s for s in ("one-block", "two-block") if when[s][0] < when["performance"][1]
            and when["performance"][0] < when[s][1]], "with live off, it ran beside another chapter"


def test_the_chapters_read_by_others_come_before_them():
    for spec in CHAPTERS:
        assert all(STEMS.index(s) < STEMS.index(spec.stem) for s in spec.after), spec.stem


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_a_bad_number_of_jobs_is_refused_in_one_line(root, jobs):
    from robo.book.reproduce import reproduce
    with pytest.raises(ValueError, match=r"^jobs must be a positive integer \(chapters executed at once\), got"):
        reproduce(jobs=jobs)
    assert not (root / "book" / "figures").exists()
