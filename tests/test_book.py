"""The chapters: parameters cells, papermill execution, results files, overrides, errors and the build."""
import ast
import contextlib
import json
import re
import shutil
from pathlib import Path

import nbformat
import pytest
from conftest import FAILED, REPO, half_written, robo_main

from robo.blockworld.families import parse_family
from robo.blockworld.readings import Readings
from robo.book.chapters import CHAPTERS
from robo.paper import experiments


def parameters_cell(stem):
    nb = nbformat.read(REPO / "notebooks" / f"{stem}.ipynb", as_version=4)
    tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    return nb, tagged


@pytest.mark.parametrize("spec", CHAPTERS, ids=lambda c: c.stem)
def test_each_notebook_has_one_parameters_cell_of_assignments_and_no_outputs(spec):
    nb, tagged = parameters_cell(spec.stem)
    assert len(tagged) == 1
    assert all(isinstance(node, ast.Assign) for node in ast.parse(tagged[0].source).body), "only assignments"
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "notebooks are stored without outputs"


def test_the_parameters_cell_is_written_from_the_declaration_and_a_written_one_is_left_alone(tmp_path):
    from robo.book import parameters_cell as cell
    from robo.book.chapters import chapter
    spec = chapter("learning")
    path = tmp_path / "learning.ipynb"
    nb = nbformat.read(REPO / "notebooks" / "learning.ipynb", as_version=4)
    parameters_cell_of(nb).source = "gamma = 0.5\nsteps = 7"  # a stale cell: an old default, parameters missing
    nbformat.write(nb, path)
    assert cell.write(spec, path)
    written = nbformat.read(path, as_version=4)
    values = {node.targets[0].id: ast.literal_eval(node.value)
              for node in ast.parse(parameters_cell_of(written).source).body}
    assert values == spec.defaults and list(values) == [p.name for p in spec.parameters]
    assert values["gamma"] == 0.95 and values["steps"] == 200_000 and values["b3"] == "1,2 6,3"
    others = [c for c in written.cells if c is not parameters_cell_of(written)]
    assert others == [c for c in nb.cells if c is not parameters_cell_of(nb)], "nothing else changes"
    before = path.read_bytes()
    assert not cell.write(spec, path) and path.read_bytes() == before


def parameters_cell_of(nb):
    return next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))


def every_chapter_has_run(root: Path, monkeypatch) -> None:
    """``root``, with a copy of the notebooks, as the project, where every chapter has results: `robo reproduce
    --only STEM` runs STEM and the pages that read all, no other."""
    from robo import paths
    shutil.copytree(REPO / "notebooks", root / "notebooks")
    monkeypatch.setenv("ROBO_ROOT", str(root))
    for spec in CHAPTERS:
        paths.results(spec.stem).parent.mkdir(parents=True, exist_ok=True)
        paths.results(spec.stem).write_text("{}")


def test_reproduce_writes_the_parameters_cell_of_each_chapter_it_runs_and_no_other(tmp_path, monkeypatch):
    from robo.book import parameters_cell as cell
    from robo.book import reproduce
    from robo.book.chapters import chapter
    every_chapter_has_run(tmp_path, monkeypatch)
    for stem in ("formalism", "utility"):  # both stale
        nb = nbformat.read(tmp_path / "notebooks" / f"{stem}.ipynb", as_version=4)
        parameters_cell_of(nb).source = "gamma = 0.5"
        nbformat.write(nb, tmp_path / "notebooks" / f"{stem}.ipynb")
    ran = []
    monkeypatch.setattr(reproduce, "schedule", lambda steps, run, done, jobs: ran.extend(s for s, _ in steps))
    assert reproduce.reproduce(only=["formalism"], build_book=False, fresh_kernels=True) == 0
    assert "formalism" in ran and "utility" not in ran
    cells = {stem: parameters_cell_of(nbformat.read(tmp_path / "notebooks" / f"{stem}.ipynb", as_version=4)).source
             for stem in ("formalism", "utility")}
    assert cells == {"formalism": cell.source(chapter("formalism")), "utility": "gamma = 0.5"}


@pytest.mark.parametrize("fresh", [False, True])
def test_the_kernels_are_forked_from_one_server_for_the_chapters_run_unless_fresh_ones_are_asked_for(
        tmp_path, monkeypatch, fresh):
    from robo import paths
    from robo.book import kernels, reproduce
    every_chapter_has_run(tmp_path, monkeypatch)
    servers, given = [], []

    @contextlib.contextmanager
    def server(notebooks, where):
        servers.append(([Path(n).stem for n in notebooks], where))
        yield "the server's address"
    monkeypatch.setattr(kernels, "server", server)
    monkeypatch.setattr(reproduce, "schedule", lambda steps, run, done, jobs: given.append(run.keywords))
    done = robo_main("reproduce", "--only", "formalism", "--no-build", *(["--fresh-kernels"] if fresh else []))
    assert done.returncode == 0, done.stderr
    assert given[0]["kernel_server"] == (None if fresh else "the server's address")
    stems = [stem for stem, _ in reproduce.plan(["formalism"])]
    assert servers == ([] if fresh else [(stems, paths.scratch())])


@pytest.mark.parametrize("spec", CHAPTERS, ids=lambda c: c.stem)
def test_every_code_cell_is_folded_and_a_chapter_with_parameters_says_them(spec):
    nb, tagged = parameters_cell(spec.stem)
    code = [c for c in nb.cells if c.cell_type == "code"]
    shown = [c for c in code if c.metadata.get("tags") != ["remove-cell"]]  # the first cell installs robo, unshown
    assert len(code) - len(shown) <= 1
    assert all("hide-input" in c.metadata.get("tags", []) for c in shown), "every code cell shown is tagged hide-input"
    opening = [c for c in code if "robo.book.chapter.open(" in c.source]
    assert len(opening) == 1 and code.index(opening[0]) == code.index(tagged[0]) + 1, "the first code cell opens"
    assert ("ch.show_parameters()" in opening[0].source) == bool(spec.parameters)


def test_the_parameters_sentence_lists_the_values_and_marks_those_set():
    from robo.book.chapter import Chapter
    from robo.book.chapters import chapter
    defaults = {p.name: p.check(p.default) for p in chapter("one-block").parameters}
    plain = Chapter("one-block", defaults).parameters_sentence()
    assert plain.startswith("This page ran with its default parameters: `gamma` = 0.95, `sensor_range` = 5,")
    assert "`lateral` = turn" in plain and "**" not in plain
    changed = Chapter("one-block", {**defaults, "gamma": 0.9}).parameters_sentence()
    assert "**`gamma` = 0.9** (default 0.95)" in changed and "the one in bold was set" in changed
    assert Chapter("rerun", {}).parameters_sentence() == "This page has no parameters."


def test_every_chapter_executed_and_wrote_its_results(small_book):
    for spec in CHAPTERS:
        assert (small_book / "book" / f"{spec.stem}.ipynb").exists()
        results = json.loads((small_book / "book" / "results" / f"{spec.stem}.json").read_text())
        assert set(results["parameters"]) == set(spec.defaults)
    one = json.loads((small_book / "book" / "results" / "one-block.json").read_text())
    assert round(one["utility_min"], 3) == 13.584 and round(one["utility_max"], 3) == 14.873
    assert (small_book / "book" / "scorecard.csv").exists()
    assert (small_book / "_build" / "html" / "index.html").exists()


def test_figures_and_tables_are_written_for_download(small_book):
    figures = small_book / "book" / "figures" / "one-block"
    assert (figures / "utility.png").stat().st_size > 0 and (figures / "utility.svg").stat().st_size > 0
    assert (small_book / "book" / "tables" / "one-block" / "ranking.csv").exists()
    html = (small_book / "_build" / "html" / "book" / "one-block.html").read_text()
    assert "utility.png" in html and "ranking.csv" in html


def test_a_page_shows_the_png_it_offers_at_the_size_the_figure_is_drawn(small_book):
    import base64

    import matplotlib
    from PIL import Image

    from robo.book.chapter import DPI
    nb = nbformat.read(small_book / "book" / "one-block.ipynb", as_version=4)
    shown = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    files = {p.read_bytes(): p for p in (small_book / "book" / "figures" / "one-block").glob("*.png")}
    assert shown and len(shown) == len(files)
    for output in shown:
        data = base64.b64decode(output.data["image/png"])
        assert data in files, "the page shows the very file it offers"
        with Image.open(files[data]) as image:  # drawn at DPI, shown at the size matplotlib draws it on screen
            shown_at = image.width * matplotlib.rcParamsDefault["figure.dpi"] / DPI
            assert abs(output.metadata["image/png"]["width"] - shown_at) <= 1


def test_every_table_of_every_page_is_captioned_whole_and_shows_no_nan(small_book):
    for page in sorted((small_book / "_build" / "html" / "book").glob("*.html")):
        html = page.read_text()
        frames = re.findall(r'<table[^>]*class="dataframe[^"]*"', html)
        assert all("robo-table" in t for t in frames), f"{page.name}: a table not shown by Chapter.table"
        figures = re.findall(r'<figure class="robo-table"[^>]*><figcaption>([^<]+)</figcaption>', html)
        assert len(figures) == len(frames), f"{page.name}: a table without a caption"
        shown = [re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", html, re.S)]
        assert not [c for c in shown if c.lower() == "nan" or c in ("…", "...")], f"{page.name}: NaN or a cut"
    two = (small_book / "_build" / "html" / "book" / "two-block.html").read_text()
    assert "The ranking of every two-block world, best first, 2,016 rows" in two and "ranking.csv" in two


def test_pages_carry_their_provenance(small_book):
    nb = nbformat.read(small_book / "book" / "how-many-blocks.ipynb", as_version=4)
    injected = [c for c in nb.cells if "injected-parameters" in c.metadata.get("tags", [])]
    assert len(injected) == 1 and "hide-input" in injected[0].metadata.tags, "papermill's cell is folded too"
    said = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if "This page ran with" in o.get("data", {}).get("text/markdown", "")]
    assert len(said) == 1 and "**`runs` = 2** (default 30)" in said[0]["data"]["text/markdown"]
    provenance = nb.cells[-1]
    assert "provenance" in provenance.metadata.tags
    assert "| `runs` | `2` | set |" in provenance.source and "| numpy |" in provenance.source


def test_the_build_page_lists_every_chapter_with_its_time_cache_parameters_and_commit(small_book):
    import pandas as pd
    table = pd.read_csv(small_book / "book" / "tables" / "build" / "chapters.csv", keep_default_na=False)
    assert list(table.chapter) == [c.stem for c in CHAPTERS if c.stem != "build"]
    for _, row in table.iterrows():
        nb = nbformat.read(small_book / "book" / f"{row.chapter}.ipynb", as_version=4)
        assert row.seconds == round(nb.metadata.papermill.duration, 1)
        assert row.commit == nb.metadata.robo.commit and row.commit in nb.cells[-1].source  # the provenance cell's
        assert row["executed (UTC)"] == nb.metadata.papermill.start_time[:16].replace("T", " ")
        cache = json.loads((small_book / "book" / "results" / f"{row.chapter}.json").read_text())["cache"]
        assert (row["cache hits"], row["cache misses"]) == (cache["hits"], cache["misses"])
    how_many = table.set_index("chapter").loc["how-many-blocks"]
    assert "runs=2" in how_many["parameters not at their defaults"]
    assert table.set_index("chapter").loc["formalism", "parameters not at their defaults"] == "none"
    assert (table["cache misses"] > 0).any(), "the small book starts from an empty cache"
    html = (small_book / "_build" / "html" / "book" / "build.html").read_text()
    assert all(c.stem in html for c in CHAPTERS)
    from robo.engine.distributed import machine
    built = json.loads((small_book / "book" / "results" / "build.json").read_text())
    here = machine()
    assert built["machine_sentence"] == f"They ran on a {here['cores']}-core {here['cpu']}."
    assert built["n_machines"] == 1
    assert built["slowest_seconds"] <= built["wall_seconds"] <= built["total_seconds"] + 60, "first start to last end"


@pytest.mark.long
def test_a_rerun_takes_its_expensive_results_from_the_cache_and_the_build_page_says_so(rerun):
    import pandas as pd
    root, done = rerun.root, rerun.done  # another chapter fails in the same run: the others are still made as ever
    assert FAILED in done.stderr, done.stderr[-2000:]
    # what the killed run cached, the run after it reads
    cache = json.loads((root / "book" / "results" / "one-block.json").read_text())["cache"]
    assert cache["misses"] == 0 and cache["hits"] >= 1
    table = pd.read_csv(root / "book" / "tables" / "build" / "chapters.csv").set_index("chapter")
    assert table.loc["one-block", "expensive results"] in ("from the cache", f"all {cache['hits']} from the cache")
    built = json.loads((root / "book" / "results" / "build.json").read_text())
    assert built["n_from_cache"] >= 1 and "from the cache" in built["cache_sentence"]


def test_scorecard_lists_every_published_number(small_book):
    import pandas as pd

    from robo.book.scorecard import STATUSES
    from robo.paper.published import PUBLISHED
    table = pd.read_csv(small_book / "book" / "scorecard.csv")
    assert len(table) == len(PUBLISHED)
    assert list(table.columns) == ["section", "quantity", "published", "reproduced", "abs_diff", "status", "note"]
    assert set(table.status) <= set(STATUSES)
    exact = table[table.quantity == "highest utility"]
    assert list(exact.status) == ["exact"]


@pytest.mark.long
def test_rerun_with_an_override_recomputes_that_chapter(small_book, rerun):
    root, done = rerun.root, rerun.done  # a copy: the shared small book keeps its defaults for the tests after it
    assert FAILED in done.stderr, done.stderr[-2000:]
    results = json.loads((root / "book" / "results" / "one-block.json").read_text())
    expected = experiments.rank(parse_family("one-block"), Readings(gamma=0.9))
    assert results["parameters"]["gamma"] == 0.9
    assert results["utility_max"] == pytest.approx(expected.utility.max(), abs=1e-9)
    assert results["utility_min"] == pytest.approx(expected.utility.min(), abs=1e-9)
    assert round(results["utility_max"], 3) != 14.873
    import pandas as pd
    table = pd.read_csv(root / "book" / "scorecard.csv")  # the scorecard ran after, and says so
    assert table[table.section == "9.2"].note.str.startswith("run with gamma=0.9 (default 0.95)").all()
    assert not table[table.section == "9.3"].note.fillna("").str.contains("gamma").any()
    shared = json.loads((small_book / "book" / "results" / "one-block.json").read_text())
    assert shared["parameters"]["gamma"] == 0.95 and round(shared["utility_max"], 3) == 14.873


@pytest.mark.parametrize("args, message", [
    (["-p", "gamma", "1.2"], "gamma must be in [0, 1)"),
    (["-p", "runs", "-1"], "must be an integer >= 2"),
    (["-p", "family", "seven-block"], "unknown family"),
    (["-p", "scheduler", "tcp://nowhere"], "malformed scheduler"),
    (["-p", "lateral", "diagonal"], "must be one of turn, sidestep"),
    (["-p", "nonsense", "1"], "no chosen chapter declares parameter 'nonsense'"),
    (["--only", "no-such-chapter"], "unknown chapter"),
    (["-p", "gamma", "0.9", "-p", "gamma", "0.8"], "each parameter may be set once"),
])
def test_bad_parameters_fail_at_once_with_one_line(tmp_path, args, message):
    done = robo_main("reproduce", *args, env={"ROBO_ROOT": str(tmp_path), "ROBO_CACHE": str(tmp_path / ".cache")})
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robo: error:") and message in lines[0], done.stderr
    assert not (tmp_path / "book").exists(), "nothing is written"


def test_a_bad_parameter_inside_papermill_fails_with_a_one_line_message(tmp_path):
    import papermill
    with pytest.raises(papermill.PapermillExecutionError) as err:
        papermill.execute_notebook(str(REPO / "notebooks" / "one-block.ipynb"), str(tmp_path / "out.ipynb"),
                                   parameters={"gamma": 2.0}, kernel_name="python3", progress_bar=False,
                                   cwd=str(tmp_path))
    assert err.value.ename == "InputError" and "gamma must be in [0, 1)" in err.value.evalue
    assert "\n" not in err.value.evalue


def test_the_three_block_family_help_counts_the_family():
    from robo.book.chapters import chapter
    assert chapter("three-block").parameter("family").help.endswith(f"all {len(parse_family('three-block').worlds):,}")


def test_the_tie_rule_defaults_to_the_stored_evidence():
    from robo.book.chapters import chapter
    from robo.paper.recovered import load
    for stem in ("extension", "optimal-actions"):
        assert chapter(stem).parameter("tie_rule").default == load().tie_rule


def test_scorecard_page_links_the_unrounded_csv_and_counts_its_stand_ins(small_book):
    import pandas as pd
    html = (small_book / "_build" / "html" / "book" / "scorecard.html").read_text()
    assert "_downloads" in html and "scorecard.csv" in html
    table = pd.read_csv(small_book / "book" / "scorecard.csv")
    results = json.loads((small_book / "book" / "results" / "scorecard.json").read_text())
    held = table[(table.status == "not-reproducible") & table.note.str.contains("in place of")]
    assert results["n_stand_in"] == len(held)
    assert results["n_not_reproducible"] == (table.status == "not-reproducible").sum()
    # with every lost world reconstructed (B1 adopted), no row rests on a stand-in, and the page says so
    assert results["stand_in"].startswith(f"{len(held)} rows rest on" if len(held) else "No row rests on")


@pytest.mark.long
def test_a_failing_chapter_leaves_its_report_and_the_others_still_run(rerun):
    root, done, before = rerun.root, rerun.done, rerun.before
    assert done.returncode == 1, done.stderr[-2000:]
    assert FAILED in done.stderr
    report = nbformat.read(root / "_build" / "reports" / "rerun.ipynb", as_version=4)
    failing = [c for c in report.cells if c.cell_type == "code" and "made to fail" in c.source]
    assert failing and failing[0].outputs[0].output_type == "error"
    log = (root / "_build" / "reports" / "rerun.log").read_text()
    assert "RuntimeError: made to fail" in log and "raise RuntimeError" in log
    for stem, mtime in before.items():  # the chapters given with it, and the pages that read every result, ran
        assert (root / "book" / f"{stem}.ipynb").stat().st_mtime_ns > mtime
    assert not (root / "_build" / "reports" / "one-block.log").exists()


@pytest.mark.long
def test_a_killed_reproduce_leaves_nothing_half_written_and_runs_again(rerun):
    assert rerun.midway, "the chapter finished before it could be killed"
    assert rerun.left == [], "nothing is left half written"
    assert FAILED in rerun.done.stderr, rerun.done.stderr[-2000:]  # the chapter made to fail, and no other
    assert json.loads((rerun.root / "book" / "results" / "one-block.json").read_text())["n_worlds"] == 64


def test_half_written_finds_a_temporary_file_and_files_cut_short(tmp_path):
    (tmp_path / "figures").mkdir()
    png = b"\x89PNG\r\n\x1a\n" + b"\x00" * 16 + b"IEND\xaeB`\x82"
    (tmp_path / "figures" / "whole.png").write_bytes(png)
    (tmp_path / "figures" / "cut.png").write_bytes(png[:-4])
    (tmp_path / "results.json").write_text('{"a": 1}')
    (tmp_path / "cut.json").write_text('{"a": ')
    (tmp_path / "page.ipynb").write_text('{"cells": [')
    (tmp_path / ".page.ipynb.123.tmp").write_text("")
    found = sorted(f.split()[-1].removeprefix(str(tmp_path) + "/") for f in half_written(tmp_path))
    assert found == [".page.ipynb.123.tmp", "cut.json", "figures/cut.png", "page.ipynb"]  # not the whole ones
