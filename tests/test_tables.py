"""How the book shows a table (robo.book.tables, Chapter.table): captions, no index, dashes, badges, notes, CSV."""
import re

import numpy as np
import pandas as pd
import pytest
from test_scorecard import results as scorecard_results

from robo.book import tables
from robo.book.chapter import Chapter
from robo.book.scorecard import SHOWN_DECIMALS, scorecard


def frame():
    return pd.DataFrame({"section": ["Ex. 1", "9.3", "9.3"], "quantity": ["V(π*) <in> B1", "a", "b"],
                         "published": [18.511, 632.0, 11.195], "reproduced": [18.510521, np.nan, 11.31627],
                         "status": ["exact", "not-reproducible", "differs"],
                         "note": ["first note", "", "first note"]})


def cells(html):
    return [re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", html, re.S)]


def test_whole_floats_show_as_integers_the_others_at_the_places_asked():
    shown = cells(tables.html(pd.DataFrame({"x": [100.0, 0.5, 2 / 3, np.nan], "n": [1, 2, 3, 4]}), "c", "k", 3))
    assert shown == ["x", "n", "100", "1", "0.500", "2", "0.667", "3", "—", "4"]


def test_a_table_has_its_caption_no_index_and_a_dash_for_a_missing_value():
    out = tables.html(frame(), "Every published number", "scorecard-scorecard", decimals=3)
    assert "<figcaption>Every published number</figcaption>" in out
    assert "row_heading" not in out and "index_name" not in out  # no column of pandas' row numbers
    shown = cells(out)
    assert shown[:6] == ["section", "quantity", "published", "reproduced", "status", "note"]
    assert "—" in shown and not any(c.lower() == "nan" for c in shown)
    assert "18.511" in shown and "18.510521" not in shown  # shown at three places
    assert "V(π*) &lt;in&gt; B1" in out  # text is escaped


def test_badges_and_numbered_notes_shared_by_equal_notes():
    out = tables.html(frame(), "c", "k", decimals=3, badge="status", notes="note")
    assert re.findall(r'robo-badge robo-badge-([a-z-]+)">', out) == ["exact", "not-reproducible", "differs"]
    assert re.findall(r'href="#k-note-(\d)"', out) == ["1", "1"]  # the empty note has no number
    assert re.findall(r'<li id="k-note-(\d)">([^<]*)</li>', out) == [("1", "first note")]
    plain = tables.text(frame(), "c", decimals=3, notes="note")
    assert "[1] first note" in plain and "nan" not in plain.lower() and "—" in plain


def test_a_shown_index_is_a_named_first_column():
    df = pd.DataFrame({"pi_1*": [18.4, np.nan]}, index=pd.Index(["B1", "B2"], name="world"))
    shown = cells(tables.html(df, "c", "k", decimals=2, index=True))
    assert shown == ["world", "pi_1*", "B1", "18.40", "B2", "—"]


def test_long_tables_scroll_and_too_long_ones_are_refused():
    assert "robo-long" not in tables.html(pd.DataFrame({"x": range(tables.LONG_ROWS)}), "c", "k")
    assert "robo-long" in tables.html(pd.DataFrame({"x": range(tables.LONG_ROWS + 1)}), "c", "k")
    with pytest.raises(ValueError, match="at most 1000 rows"):
        tables.html(pd.DataFrame({"x": range(tables.MAX_ROWS + 1)}), "c", "k")


@pytest.mark.parametrize("caption", ["", "  ", None])
def test_a_table_without_a_caption_is_refused(caption):
    with pytest.raises(ValueError, match="caption"):
        tables.html(frame(), caption, "k")


def test_chapter_table_writes_the_csv_unrounded(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROBO_ROOT", str(tmp_path))
    ch = Chapter("scorecard", {"close": 0.01})
    ch.table(frame(), "numbers", "Some numbers", decimals=1)
    back = pd.read_csv(tmp_path / "book" / "tables" / "scorecard" / "numbers.csv")
    assert back.reproduced[0] == 18.510521 and list(back.columns) == list(frame().columns)
    ch.download(frame(), "all", "Every number")
    assert (tmp_path / "book" / "tables" / "scorecard" / "all.csv").exists()


def test_the_scorecard_shows_whole_numbers_whole_and_no_nan():
    table = scorecard(scorecard_results(extension={"B1_reconstructed": False}))
    assert table.reproduced.isna().any()
    out = tables.html(table, "Every published number beside ours", "s", decimals=SHOWN_DECIMALS, badge="status",
                      notes="note")
    shown = cells(out)
    assert "NaN" not in out and "nan" not in shown and "—" in shown
    assert "2016" in shown and "2016.000" not in shown and "19.264" in shown
