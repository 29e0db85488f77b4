"""The built book in headless Chromium: every page loads offline, without console errors, with its figures.

Runs on the small book built by `make test`, or on ROBO_BOOK_HTML (CI: the full book `make book` built).
"""
import os
import re
import shutil
from pathlib import Path

import pytest

from robo.book.pdf import CHROMIUM_ARGS, serve

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
pytestmark = pytest.mark.xdist_group("small_book")  # with the other tests of the small book: it is built once

ARGS = list(CHROMIUM_ARGS)


@pytest.fixture(scope="module")
def html(request):
    if os.environ.get("ROBO_BOOK_HTML"):
        return Path(os.environ["ROBO_BOOK_HTML"]).resolve()
    return request.getfixturevalue("small_book") / "_build" / "html"


@pytest.fixture(scope="module")
def server(html):
    with serve(html) as url:
        yield url


def pages(html: Path):
    return sorted(p.relative_to(html).as_posix() for p in html.rglob("*.html")
                  if p.name not in ("genindex.html", "search.html") and "_static" not in p.parts)


def test_the_root_serves_a_favicon(html):
    # the root index.html only redirects, so a browser asks the server for /favicon.ico
    assert (html / "favicon.ico").read_bytes()[:4] == b"\x00\x00\x01\x00", "an ICO file"


def test_no_page_loads_anything_from_the_network(html):
    pattern = re.compile(r"""<(?:script|link|img)[^>]+(?:src|href)=["'](https?:)?//""")
    for page in pages(html):
        assert not pattern.search((html / page).read_text()), f"{page} loads from the network"


def test_every_page_loads_with_its_figures_and_no_console_errors(html, server, tmp_path):
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing: apt-get install chromium")
        pytest.skip("Chromium is not installed here (apt-get install chromium); CI installs it")
    from playwright.sync_api import sync_playwright
    shots = Path(os.environ.get("ROBO_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    listed = pages(html)
    assert "index.html" in listed and "book/one-block.html" in listed
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for page_name in listed:
            page = browser.new_page(viewport={"width": 1280, "height": 1600})
            problems = []
            note = problems.append
            page.on("console", lambda m, note=note: note(f"console {m.type}: {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e, note=note: note(f"page error: {e}"))
            page.on("requestfailed", lambda r, note=note: note(f"failed: {r.url}"))
            page.on("request", lambda r, note=note: note(f"off-line request: {r.url}")
                    if not r.url.startswith((server, "data:", "blob:")) else None)
            response = page.goto(f"{server}/{page_name}", wait_until="load")
            assert response is not None and response.ok, page_name
            page.wait_for_timeout(300)
            broken = page.evaluate(
                "[...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)")
            assert broken == [], f"{page_name}: images that did not load: {broken}"
            assert problems == [], f"{page_name}: {problems}"
            page.screenshot(path=str(shots / (page_name.replace("/", "_") + ".png")))
            page.close()
        browser.close()


def test_math_is_typeset_by_the_local_mathjax(html, server):
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing: apt-get install chromium")
        pytest.skip("Chromium is not installed here; CI installs it")
    from playwright.sync_api import sync_playwright
    assert (html / "_static" / "mathjax" / "tex-chtml.js").exists()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page()
        page.goto(f"{server}/book/utility.html", wait_until="load")
        page.wait_for_function("window.MathJax && document.querySelectorAll('mjx-container').length > 0", timeout=20000)
        browser.close()
