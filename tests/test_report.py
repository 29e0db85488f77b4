"""The replication report: 4 to 8 pages in the form of a ReScience C article, with its sections, the scorecard's
totals and the rows that are not exact as the results record them, found by pdftotext; its link from the landing
page.

Runs on ROBO_REPORT_PDF (`make report`: the full book's report, which must exist) or, inside `make test`, on the
small book, printed here.
"""
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from conftest import REPO, robo_in
from test_pdf import links_to_its_copy_in_the_site, refused_as_not_executed, text_of, tool

from robo.book import report
from robo.paper.published import published

# Both print with Chromium from a jupyter-book build of the same small book: one worker runs them in turn.
pytestmark = [pytest.mark.xdist_group("prints"), pytest.mark.long]

MIN_PAGES, MAX_PAGES = 4, 8
SECTIONS = ("1 What the paper claims", "2 How it was reproduced", "3 The scorecard", "4 The recovered figures",
            "5 Beyond the paper", "6 Cost", "References")


@pytest.fixture(scope="module")
def printed(request):
    """The project root and its report."""
    if os.environ.get("ROBO_REPORT_PDF"):
        pdf = Path(os.environ["ROBO_REPORT_PDF"]).resolve()
        if not pdf.is_file():
            pytest.fail(f"{pdf} is missing: `make report` writes it")
        return pdf.parents[2], pdf  # the project whose _build/pdf holds it
    if shutil.which("chromium") is None and not Path("/usr/bin/chromium").exists():
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing: apt-get install chromium")
        pytest.skip("Chromium is not installed here (apt-get install chromium); CI installs it")
    root = request.getfixturevalue("small_book")
    done = robo_in(root, "report")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.strip() == f"wrote {root / '_build' / 'pdf' / 'report.pdf'}"
    return root, root / "_build" / "pdf" / "report.pdf"


@pytest.fixture(scope="module")
def text(printed):
    return " ".join(text_of(printed[1]).split())


def results(root: Path, stem: str) -> dict:
    return json.loads((root / "book" / "results" / f"{stem}.json").read_text())


def test_the_report_has_4_to_8_pages(printed):
    info = subprocess.run([tool("pdfinfo"), str(printed[1])], capture_output=True, text=True, check=True).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)$", info, re.M).group(1))
    assert MIN_PAGES <= pages <= MAX_PAGES, f"{pages} pages"


def test_the_report_has_the_form_and_the_sections_of_a_replication(text):
    assert text.count(report.JOURNAL) >= 2, "the title block and the page headers"
    assert report.TITLE in text and "A replication of" in text
    at = [text.find(s) for s in SECTIONS]
    assert -1 not in at and at == sorted(at), dict(zip(SECTIONS, at))


def test_the_report_states_the_scorecards_totals_and_the_empty_worlds_utility(printed, text):
    root, _ = printed
    card = results(root, "scorecard")
    counts = {s: card[f"n_{s}"] for s in ("numbers", "exact", "close", "differs", "not_reproducible")}
    assert (f"Of {counts['numbers']} published numbers: {counts['exact']} exact, {counts['close']} close, "
            f"{counts['differs']} differ and {counts['not_reproducible']} not reproducible.") in text
    empty = published("example3_B0_pi0", "extension")
    ours = results(root, "extension")["example3_B0_pi0"]
    assert f"is printed {empty.printed} and comes out {ours:.3f}" in text, "Example 3's empty world, 19.264"


def test_the_report_lists_every_row_that_is_not_exact_with_its_numbers(printed, text):
    root, _ = printed
    table = pd.read_csv(root / "book" / "scorecard.csv")
    other = table[table.status != "exact"]
    start = text.index("Table 3")
    listed = text[start:text.index(SECTIONS[3], start)]
    assert f"Table 3 lists the {len(other)} numbers that are not exact" in text
    for row in other.itertuples():
        assert row.quantity in listed and published_as(row.published) in listed, row.quantity
        assert row.status in listed
        if pd.notna(row.reproduced):
            assert f"{row.reproduced:.3f}" in listed or f"{row.reproduced:.0f}" in listed, row.quantity


def published_as(value: float) -> str:
    return f"{value:.0f}" if float(value).is_integer() else f"{value:.3f}"


def test_the_landing_page_links_the_report_in_the_site(printed):
    links_to_its_copy_in_the_site(*printed)


def test_the_report_of_a_book_not_executed_is_one_line_and_status_2(tmp_path):
    shutil.copy(REPO / "_toc.yml", tmp_path / "_toc.yml")
    refused_as_not_executed(robo_in(tmp_path, "report"))
    assert not (tmp_path / "_build").exists()
