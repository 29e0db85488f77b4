"""The whole book as one PDF: at least 20 pages, every figure, the scorecard's numbers, a link from the landing page.

Runs on ROBO_BOOK_PDF (`make pdf`: the full book's PDF, which must exist) or, inside `make test`, on the small book,
printed here. pdftotext, pdfinfo and pdfimages come from Debian's poppler-utils.
"""
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import REPO, robo_in

from robo.book import tables

# Both print with Chromium from a jupyter-book build of the same small book: one worker runs them in turn.
pytestmark = [pytest.mark.xdist_group("prints"), pytest.mark.long]

MIN_PAGES = 20


def tool(name: str) -> str:
    """A poppler-utils command; missing, the test fails in CI and for `make pdf`, and is skipped elsewhere."""
    exe = shutil.which(name)
    if exe is None:
        if os.environ.get("CI") or os.environ.get("ROBO_BOOK_PDF"):
            pytest.fail(f"{name} is missing: apt-get install poppler-utils")
        pytest.skip(f"{name} is not installed here (apt-get install poppler-utils); CI installs it")
    return exe


@pytest.fixture(scope="module")
def printed(request):
    """The project root and its PDF."""
    if os.environ.get("ROBO_BOOK_PDF"):
        pdf = Path(os.environ["ROBO_BOOK_PDF"]).resolve()
        if not pdf.is_file():
            pytest.fail(f"{pdf} is missing: `make pdf` writes it")
        return REPO, pdf
    if shutil.which("chromium") is None and not Path("/usr/bin/chromium").exists():
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing: apt-get install chromium")
        pytest.skip("Chromium is not installed here (apt-get install chromium); CI installs it")
    root = request.getfixturevalue("small_book")
    done = robo_in(root, "pdf")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.strip() == f"wrote {root / '_build' / 'pdf' / 'robo.pdf'}"
    return root, root / "_build" / "pdf" / "robo.pdf"


def text_of(pdf: Path) -> str:
    return subprocess.run([tool("pdftotext"), str(pdf), "-"], capture_output=True, text=True, check=True).stdout


def test_the_pdf_has_at_least_20_pages(printed):
    _, pdf = printed
    info = subprocess.run([tool("pdfinfo"), str(pdf)], capture_output=True, text=True, check=True).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)$", info, re.M).group(1))
    assert pages >= MIN_PAGES, f"{pages} pages"


def test_the_pdf_shows_every_figure(printed):
    root, pdf = printed
    listed = subprocess.run([tool("pdfimages"), "-list", str(pdf)], capture_output=True, text=True,
                            check=True).stdout.splitlines()[2:]  # two header lines, then one line per image
    figures = list((root / "book" / "figures").glob("*/*.png"))
    assert figures and len(listed) >= len(figures), f"{len(listed)} images for {len(figures)} figures"


def next_chapter_title(root: Path, stem: str) -> str:
    """The heading of the chapter that follows ``stem`` in the table of contents (each begins a new page)."""
    toc = yaml.safe_load((root / "_toc.yml").read_text())
    files = [c["file"] for part in toc["parts"] for c in part["chapters"]]
    following = files[files.index(f"book/{stem}") + 1]
    nb = json.loads((root / f"{following}.ipynb").read_text())
    opening = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    first = "".join(opening["source"]).splitlines()[0]
    return first.lstrip("# ").replace("*", "")


def test_pdftotext_finds_the_scorecards_numbers(printed):
    root, pdf = printed
    text = " ".join(text_of(pdf).split())
    results = json.loads((root / "book" / "results" / "scorecard.json").read_text())
    counts = {s: results[f"n_{s}"] for s in ("numbers", "exact", "close", "differs", "not_reproducible")}
    sentence = (f"Of {counts['numbers']} published numbers: {counts['exact']} exact, {counts['close']} close, "
                f"{counts['differs']} differ and {counts['not_reproducible']} not reproducible.")
    assert sentence in text
    start = text.index("Every published number")  # the scorecard's table, to the next chapter
    end = text.index(" ".join(next_chapter_title(root, "scorecard").split()), start)
    table = text[start:end]
    shown = pd.read_csv(root / "book" / "scorecard.csv")
    decimals = results["decimals"]
    show = tables.shown_as(decimals)  # as the page shows them; a missing value is a dash
    values = [show(v) for v in pd.concat([shown.published, shown.reproduced]) if pd.notna(v)]
    for value in dict.fromkeys(values):
        found = len(re.findall(rf"(?<![\d.]){re.escape(value)}(?![\d])", table))
        assert found >= values.count(value), f"{value}: {found} times in the table, in {values.count(value)} rows"


def test_the_landing_page_links_the_pdf_in_the_site(printed):
    links_to_its_copy_in_the_site(*printed)


def links_to_its_copy_in_the_site(root: Path, pdf: Path) -> None:
    """The landing page of the site in ``root`` links ``pdf``'s copy at the site's root, and only that."""
    site = root / "_build" / "html"
    page = site / "book" / "intro.html"
    links = re.findall(rf'href="([^"]*{re.escape(pdf.name)})"', page.read_text())
    assert links, f"the landing page links {pdf.name}"
    for link in links:
        target = (page.parent / link).resolve()
        assert target == (site / pdf.name).resolve() and target.read_bytes() == pdf.read_bytes()


def test_the_pdf_of_a_book_not_executed_is_one_line_and_status_2(tmp_path):
    shutil.copy(REPO / "_toc.yml", tmp_path / "_toc.yml")
    refused_as_not_executed(robo_in(tmp_path, "pdf"))
    assert not (tmp_path / "_build" / "pdf").exists()


def refused_as_not_executed(done) -> None:
    """``done`` (a command run on a project whose book has not been executed) ended with one line and status 2."""
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robo: error: the book has not been executed"), done.stderr
