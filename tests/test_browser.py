"""The built book in headless Chromium: every page loads offline, without console errors, with its figures.

Runs on the small book built by `make test`, or on ROBO_BOOK_HTML (CI: the full book `make book` built).
"""
import os
import re
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from robo.book.pdf import CHROMIUM_ARGS, serve

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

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


# Pages open at once: each waits on the server and on its scripts as much as it renders. They share one browser
# context, as a reader's tabs share a cache: the theme's scripts and MathJax are fetched and compiled once.
AT_ONCE = 4
VIEWPORT = {"width": 1280, "height": 1600}


def need_chromium() -> None:
    """Skip where Chromium is missing; in CI, fail."""
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing: apt-get install chromium")
        pytest.skip("Chromium is not installed here (apt-get install chromium); CI installs it")


@pytest.mark.long
def test_every_page_loads_with_its_figures_and_no_console_errors(html, server):
    need_chromium()
    import asyncio

    from playwright.async_api import async_playwright
    shots = Path(os.environ["ROBO_SCREENSHOTS"]) if os.environ.get("ROBO_SCREENSHOTS") else None  # on request
    if shots:
        shots.mkdir(parents=True, exist_ok=True)
    listed = pages(html)
    assert "index.html" in listed and "book/one-block.html" in listed

    async def check(context, page_name: str, slots: asyncio.Semaphore) -> list[str]:
        """What is wrong with one page: nothing when it loads, with its images, and logs no error."""
        async with slots:
            page = await context.new_page()
            problems = []
            note = problems.append
            page.on("console", lambda m: note(f"console {m.type}: {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e: note(f"page error: {e}"))
            page.on("requestfailed", lambda r: note(f"failed: {r.url}"))
            page.on("request", lambda r: note(f"off-line request: {r.url}")
                    if not r.url.startswith((server, "data:", "blob:")) else None)
            response = await page.goto(f"{server}/{page_name}", wait_until="load")
            if response is None or not response.ok:
                note(f"status {None if response is None else response.status}")
            await page.wait_for_timeout(300)
            broken = await page.evaluate(
                "[...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)")
            if broken:
                note(f"images that did not load: {broken}")
            if shots:
                await page.screenshot(path=str(shots / (page_name.replace("/", "_") + ".png")))
            await page.close()
            return problems

    async def check_all() -> dict[str, list[str]]:
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            context = await browser.new_context(viewport=VIEWPORT)
            slots = asyncio.Semaphore(AT_ONCE)
            found = await asyncio.gather(*(check(context, name, slots) for name in listed))
            await browser.close()
        return dict(zip(listed, found))

    with ThreadPoolExecutor(1) as thread:  # a loop of its own: the module's synchronous Chromium may hold this one
        problems = thread.submit(asyncio.run, check_all()).result()
    assert len(problems) == len(listed)
    assert {name: found for name, found in problems.items() if found} == {}


@pytest.fixture(scope="module")
def chromium():
    """Chromium through Playwright's synchronous API, one for the module's tests; each test opens a context of its
    own in it, with a cache and storage of its own."""
    need_chromium()
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield browser
        browser.close()


@pytest.fixture
def page(chromium):
    """A page in a new context of the module's Chromium."""
    context = chromium.new_context(viewport=VIEWPORT)
    yield context.new_page()
    context.close()


def test_math_is_typeset_by_the_local_mathjax(html, server, page):
    assert (html / "_static" / "mathjax" / "tex-chtml.js").exists()
    page.goto(f"{server}/book/utility.html", wait_until="load")
    page.wait_for_function("window.MathJax && document.querySelectorAll('mjx-container').length > 0", timeout=20000)


@pytest.mark.parametrize("where", ["server", "file"])
def test_the_explorer_reads_the_best_two_block_world_and_draws_its_actions(html, server, where, page):
    # from a web server, and from the file system as `make book` tells the reader to open it (file://)
    from robo.book.explore import FILE, decode_actions, read
    data = read(html / "_static" / FILE)
    best = data["blocks"].index("0,3 3,5")
    codes = decode_actions(data["patterns"], data["alphabet"], data["actions"][best]).reshape(64, 4)
    address = f"{server}/book/explore.html" if where == "server" else (html / "book" / "explore.html").as_uri()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(address, wait_until="load")
    assert "could not read its data" not in page.inner_text("#robo-explorer")
    page.wait_for_selector('[data-cell="0,3"]')
    assert page.inner_text('[data-field="blocks"]') == "none (the empty world)"
    page.click('[data-cell="0,3"]')
    page.click('[data-cell="3,5"]')
    assert page.inner_text('[data-field="blocks"]') == "0,3 3,5"
    assert page.inner_text('[data-field="two_block"]') == "11.316"
    assert page.inner_text('[data-field="two_block_rank"]') == "1"
    assert page.inner_text('[data-field="n_states"]') == "126"
    page.click('[data-cell="5,5"]')  # a third block is refused
    assert "Two blocks at most" in page.inner_text(".robo-explorer-message")
    assert page.inner_text('[data-field="blocks"]') == "0,3 3,5"
    for h, heading in enumerate(data["headings"]):  # the second view: the arrows of each heading
        page.check(f'input[name="robo-heading"][value="{heading}"]')
        drawn = page.eval_on_selector_all(".robo-cell", "cells => cells.map(c => c.textContent)")
        expected = []
        for code in codes[:, h]:
            if code in (0, 8):
                expected.append("" if code == 0 else "?")
            else:
                expected.append("".join("\u2191\u2192\u2193\u2190"[(h + t) % 4]
                                        for a, t in enumerate(data["turns"]) if code >> a & 1))
        assert drawn == expected, heading
    page.click('[data-cell="3,5"]')  # a block clicked again is removed
    assert page.inner_text('[data-field="blocks"]') == "0,3"
    assert page.inner_text('[data-field="one_block_rank"]') == str(data["one_block_rank"][1 + 3])
    assert errors == []


def test_the_scorecard_fits_its_column_and_no_cell_reads_nan(html, server, page):
    page.goto(f"{server}/book/scorecard.html", wait_until="load")
    size = page.evaluate("""() => {
        const figure = document.querySelector('figure[data-table="scorecard-scorecard"]');
        const table = figure.querySelector('table'), box = table.parentElement;
        const column = document.querySelector('article.bd-article');
        return {table: table.getBoundingClientRect().width, column: column.getBoundingClientRect().width,
                scroll: box.scrollWidth, box: box.clientWidth,
                rows: table.querySelectorAll('tbody tr').length,
                cells: [...document.querySelectorAll('td, th')].map(c => c.textContent.trim())};
    }""")
    assert size["rows"] > 40
    assert size["table"] <= size["column"] and size["scroll"] <= size["box"], size
    assert not [c for c in size["cells"] if c.lower() == "nan"]


# The WCAG 2 contrast ratio of every piece of text shown in the article against the colour behind it: the element's
# and its ancestors' backgrounds, composited from the root down over a white canvas; the text's colour over that.
CONTRAST = """() => {
  const parse = (c) => {
    const m = c.match(/rgba?\\(([^)]+)\\)/);
    if (!m) return null;
    const p = m[1].split(/[\\s,\\/]+/).filter(Boolean).map(Number);
    return [p[0], p[1], p[2], p.length > 3 ? p[3] : 1];
  };
  const over = (top, under) => [0, 1, 2].map(i => top[i] * top[3] + under[i] * (1 - top[3])).concat([1]);
  const behind = (el) => {
    const layers = [];
    for (let e = el; e; e = e.parentElement) layers.push(parse(getComputedStyle(e).backgroundColor));
    return layers.reverse().reduce((under, top) => top && top[3] > 0 ? over(top, under) : under, [255, 255, 255, 1]);
  };
  const luminance = (c) => {
    const [r, g, b] = c.slice(0, 3).map(v => (v /= 255) <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4);
    return 0.2126 * r + 0.7152 * g + 0.0722 * b;
  };
  const shown = (el) => {
    if (!el.getClientRects().length) return false;
    for (let e = el; e; e = e.parentElement) {
      const s = getComputedStyle(e);
      if (s.visibility === "hidden" || Number(s.opacity) === 0) return false;
    }
    return true;
  };
  const out = [];
  for (const el of document.querySelectorAll("article.bd-article, article.bd-article *")) {
    const text = [...el.childNodes].filter(n => n.nodeType === 3).map(n => n.textContent).join("").trim();
    if (!text || !shown(el)) continue;
    const back = behind(el), fore = over(parse(getComputedStyle(el).color), back);
    const [hi, lo] = [luminance(fore), luminance(back)].sort((a, b) => b - a);
    out.push({text: text.slice(0, 60), ratio: (hi + 0.05) / (lo + 0.05), tag: el.tagName.toLowerCase(),
              field: el.getAttribute("data-field"), color: getComputedStyle(el).color,
              background: "rgb(" + back.slice(0, 3).map(Math.round).join(", ") + ")"});
  }
  return out;
}"""


@pytest.mark.parametrize("mode", ["light", "dark"])
def test_the_scorecard_and_the_explorer_keep_their_text_readable_in_light_and_dark_mode(server, mode, page):
    page.add_init_script(f"localStorage.setItem('mode', '{mode}')")  # the theme's switch remembers it there
    measured = {}
    for name in ("scorecard", "explore"):
        page.goto(f"{server}/book/{name}.html", wait_until="load")
        assert page.evaluate("document.documentElement.dataset.theme") == mode
        if name == "explore":  # a world, and the message a third block brings
            for cell in ("0,3", "3,5", "5,5"):
                page.click(f'[data-cell="{cell}"]')
        measured[name] = page.evaluate(CONTRAST)
    explorer = measured["explore"]
    texts = {m["text"] for m in explorer}
    assert {"Its random optimal policy over each family", "family", "Blocks", "?"} <= texts, "headings, table, board"
    assert any(m["text"].startswith("Arrows: the random optimal actions") for m in explorer), "the fieldset's legend"
    assert {"blocks", "n_states", "two_block", "two_block_rank"} <= {m["field"] for m in explorer}, "the fields"
    assert any("Two blocks at most" in m["text"] for m in explorer), "the message"
    assert len(measured["scorecard"]) > 200 and "exact" in {m["text"] for m in measured["scorecard"]}, "the badges"
    for name, found in measured.items():
        low = [m for m in found if m["ratio"] < 4.5]
        assert not low, f"{name} in {mode} mode: text below 4.5:1, {low[:5]}"
