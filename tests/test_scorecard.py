"""The scorecard: statuses, missing results, non-default runs, stand-ins and the verdicts for prose."""
import pytest

from robo.book.chapters import chapter
from robo.book.scorecard import scorecard, stand_ins, status, summary
from robo.paper.published import PUBLISHED, published

STEMS = tuple(dict.fromkeys(p.stem for p in PUBLISHED))


def by_key(table):
    return table.set_index([[p.stem for p in PUBLISHED], [p.key for p in PUBLISHED]])


def results(**changed):
    """Every chapter's results as if it reproduced every number exactly, with its default parameters."""
    out = {stem: {"parameters": {q.name: q.check(q.default) for q in chapter(stem).parameters},
                  **{f"{w}_reconstructed": True for w in ("fig2", "B1", "B2", "B3")}} for stem in STEMS}
    for p in PUBLISHED:
        out[p.stem][p.key] = p.value
    for stem, entries in changed.items():
        out[stem].update(entries)
    return out


def test_every_number_reproduced_is_exact_with_no_notes():
    table = scorecard(results())
    assert len(table) == len(PUBLISHED) and set(table.status) == {"exact"}
    assert (table.abs_diff == 0).all()
    assert summary(table, results())["n_non_default"] == 0


def test_a_missing_result_is_an_error_naming_chapter_and_key():
    r = results()
    del r["one-block"]["utility_max"]
    with pytest.raises(ValueError, match=r"chapter one-block recorded no result 'utility_max'") as err:
        scorecard(r)
    assert "\n" not in str(err.value)
    del r["two-block"]
    with pytest.raises(ValueError, match="chapter two-block has no results file"):
        scorecard(r)


def test_a_number_on_a_lost_world_not_reconstructed_is_not_reproducible_with_its_stand_in_in_the_note():
    notes = {"table1_B2_pi1": "with the world used in place of B1: 15.242"}
    r = results(extension={"B1_reconstructed": False, "notes": notes})
    del r["extension"]["table1_B1_rand"]  # no value at all: still not an error, the world is lost
    rows = scorecard(r)
    note = by_key(rows).loc[("extension", "table1_B2_pi1"), "note"]
    on_b1 = [p for p in PUBLISHED if p.stem == "extension" and "B1" in p.needs]
    lost = rows[rows.status == "not-reproducible"]
    assert len(lost) == len(on_b1)
    assert "15.242" in note and "needs the lost world B1" in note
    from robo.paper.coverage import bound
    from robo.paper.recovered import load
    proven = bound(load().record)  # the bound the stored record proves, in every B1 row's note
    assert proven["blocks"] >= 6 and proven["matching_all"] == 0
    assert all(f"no world of up to {proven['blocks']} blocks matches" in n for n in lost.note)
    held = stand_ins(r)
    assert set(held) == {p.key for p in on_b1} - {"table1_B1_rand"}
    s = summary(rows, r)
    assert s["n_stand_in"] == len(held) and s["stand_in"].startswith(f"{len(held)} rows rest on B1 (Fig. 3)")


def test_rows_from_a_run_with_other_parameters_say_so():
    r = results(**{"one-block": {"parameters": {**results()["one-block"]["parameters"], "gamma": 0.9},
                                 "utility_max": 6.9}})
    table = scorecard(r)
    ours = table[[p.stem == "one-block" for p in PUBLISHED]]
    assert ours.note.str.startswith("run with gamma=0.9 (default 0.95)").all()
    assert not table[[p.stem != "one-block" for p in PUBLISHED]].note.str.contains("run with").any()
    assert by_key(table).loc[("one-block", "utility_max"), "status"] == "differs"
    s = summary(table, r)
    assert s["n_non_default"] == len(ours) and "one-block, run with gamma=0.9" in s["non_default"]


def test_status_is_exact_at_the_printed_precision_then_close_then_differs():
    p = published("utility_max", "one-block")  # 14.873
    assert status(p, 14.8733, 0.01) == "exact" and status(p, 14.9, 0.01) == "close"
    assert status(p, 16.0, 0.01) == "differs" and status(p, None, 0.01) == "not-reproducible"
