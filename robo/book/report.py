"""The replication report: a few pages in the form of a ReScience C article, made of what the book recorded.

``robo report`` (``make report``) executes ``report/report.ipynb`` with papermill. The notebook reads only what the
chapters recorded when ``robo reproduce`` executed them: their results files (``book/results/<stem>.json``), the
scorecard (``book/scorecard.csv``) and their figures (``book/figures``). It computes nothing again, and every
number in its prose is glued (:class:`Report`). Jupyter Book builds the executed notebook as a one-page site in
``_build/report``, with the book's styles, and Chromium prints it as it prints the whole book
(:func:`robo.book.pdf.print_pdf`) to ``_build/pdf/report.pdf``; a built site gets a copy at its root, which the
landing page links to.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from robo import paths
from robo.book import launch, tables
from robo.book.chapters import CHAPTERS
from robo.book.scorecard import SHOWN_DECIMALS
from robo.errors import InputError
from robo.paper.published import TITLE as PAPER

TITLE = f"[Re] {PAPER}"
JOURNAL = "ReScience C · Replication"
# Printed, the report reads as an article: the page's own title block, compact tables, figures within the page.
PRINT_CSS = """
#jb-print-toc { display: none !important; }
span.pasted-text { font-weight: inherit !important; }
html { font-size: 9.5pt !important; }
h1 { font-size: 1.9rem !important; margin: 0 0 0.4rem !important; }
h2 { font-size: 1.3rem !important; margin: 1.1rem 0 0.4rem !important; }
p, li { text-align: justify; hyphens: auto; line-height: 1.42; }
.robo-report-masthead { border-top: 2px solid #1f2328; border-bottom: 1px solid #8c959f; padding: 0.4rem 0;
  margin: 0 0 0.8rem; font-size: 0.85rem; }
.robo-report-masthead dl { display: grid; grid-template-columns: max-content 1fr; gap: 0.1rem 0.9rem; margin: 0; }
.robo-report-masthead dt { font-weight: 600; }
.robo-report-masthead dd { margin: 0; }
.robo-report-journal { font-weight: 700; letter-spacing: 0.04em; text-transform: uppercase; margin: 0 0 0.3rem; }
figure img { max-width: 100% !important; max-height: 8.5cm; }
figure figcaption { font-size: 0.85rem; }
ol.robo-notes { font-size: 0.78rem !important; }
"""
READINGS_CAPTION = "Table 1: the readings the text leaves open, and the defaults that reproduce its numbers"


def _read_json(path: Path):
    return json.loads(path.read_text())


def check_executed() -> None:
    """:class:`InputError` in one line unless every chapter has its results file and the scorecard its table."""
    missing = [c.stem for c in CHAPTERS if not paths.results(c.stem).exists()]
    if not (paths.book() / "scorecard.csv").exists():
        missing.append("the scorecard's table")
    if missing:
        raise InputError(f"the book has not been executed (no results for {', '.join(missing)}): "
                         "run make book first")


class Report:
    """What the report's notebook calls: the recorded results, glue, its tables and its figures."""

    def __init__(self):
        check_executed()
        self.results = {c.stem: _read_json(paths.results(c.stem)) for c in CHAPTERS}
        self.scorecard = pd.read_csv(paths.book() / "scorecard.csv")
        self.glued: dict = {}

    def result(self, stem: str, key: str):
        """The value ``key`` of chapter ``stem``'s results file."""
        try:
            return self.results[stem][key]
        except KeyError:
            raise InputError(f"report: chapter {stem}'s results hold no {key!r}; run robo reproduce") from None

    def glue(self, name: str, value) -> None:
        """Glue ``value`` for ``{glue:text}`` (numbers) or ``{glue:md}`` (text), once."""
        from IPython.display import Markdown
        from myst_nb import glue
        if name in self.glued:
            raise ValueError(f"report: {name!r} is glued twice")
        self.glued[name] = value
        glue(name, Markdown(value) if isinstance(value, str) else value, display=False)

    def glue_all(self, values: dict) -> None:
        for name, value in values.items():
            self.glue(name, value)

    def facts(self) -> dict:
        """Every number and sentence the report's prose glues, read from the results (nothing computed)."""
        import robo
        from robo.blockworld.readings import CHOICES
        from robo.blockworld.simulator import ACTIONS, SENSORS
        from robo.formalism.mdp import ACCURACY
        from robo.paper.published import SECT_9_1, published
        r = self.result
        card = self.results["scorecard"]
        out = {"version": robo.__version__}
        out.update({k: card[k] for k in ("n_numbers", "n_exact", "n_close", "n_differs", "n_not_reproducible")})
        out["close"] = card["parameters"]["close"]
        out["n_other"] = int((self.scorecard.status != "exact").sum())
        out["non_default"], out["stand_in"] = card["non_default"], card["stand_in"]
        printed = {"fig2_random": ("fig2_random", "utility"), "fig2_optimal": ("fig2_optimal", "utility"),
                   "empty": ("example3_B0_pi0", "extension"), "empty_random": ("example3_B0_rand", "extension"),
                   "peak": ("peak_blocks", "how-many-blocks"), "n_one": ("n_worlds", "one-block"),
                   "one_min": ("utility_min", "one-block"), "one_max": ("utility_max", "one-block"),
                   "one_best": ("n_best", "one-block"), "one_states_min": ("states_min", "one-block"),
                   "one_states_max": ("states_max", "one-block"), "one_best_states": ("best_states", "one-block"),
                   "n_two": ("n_worlds", "two-block"), "two_classes": ("symmetry_classes", "two-block"),
                   "two_max": ("utility_max", "two-block"), "two_min": ("utility_min", "two-block"),
                   "two_states_min": ("states_min", "two-block"), "two_states_max": ("states_max", "two-block"),
                   "two_best_states": ("best_states", "two-block"), "two_worst_states": ("worst_states", "two-block")}
        for name, (key, stem) in printed.items():  # the paper's numbers, and ours recorded for them
            out[f"paper_{name}"] = published(key, stem).value
            out[f"ours_{name}"] = r(stem, key)
        out["gamma"] = self.results["extension"]["parameters"]["gamma"]
        out.update(grid=r("formalism", "grid"), n_sensors=len(SENSORS), n_actions=len(ACTIONS), accuracy=ACCURACY,
                   paper_max_blocks=SECT_9_1["max_blocks"], n_choices=len(CHOICES))
        out.update({k: r("interpretations", k) for k in ("n_all", "n_targets", "top_matches", "top_phrase",
                                                         "defaults_verdict", "literal_optimal")})
        out.update({k: r("recovered-figures", k) for k in ("matched", "unmatched", "max_blocks", "evaluations",
                                                           "n_cells", "n_match", "total_seconds")})
        lost = {"fig2": "utility", "B1": "extension", "B2": "extension", "B3": "extension"}  # where each is scored
        for world, stem in lost.items():
            out[f"status_{world}"] = r(stem, f"{world}_status")
        out["n_lost"] = len(lost)
        out["n_recovered"] = sum(bool(r(stem, f"{world}_reconstructed")) for world, stem in lost.items())
        out["recovered_phrase"] = (f"All {out['n_lost']} lost worlds were" if out["n_recovered"] == out["n_lost"] else
                                   f"{out['n_recovered']} of the {out['n_lost']} lost worlds were")
        out["counts_phrase"] = counts_phrase(card)
        out.update({f"three_{k}": r("three-block", k) for k in ("full_worlds", "full_minutes", "full_cpus",
                                                               "full_peak_gb", "full_trend_verdict")})
        out.update({"runs": r("how-many-blocks", "runs"), "paper_runs": r("how-many-blocks", "paper_runs"),
                    "peak_verdict": r("how-many-blocks", "peak_verdict"),
                    "shape_verdict": r("how-many-blocks", "shape_verdict"),
                    "states_verdict": r("predictors", "states_verdict"),
                    "similar_before": r("extension-by-similarity", "one_block_best_uniform"),
                    "similar_after": r("extension-by-similarity", "one_block_best_similar"),
                    "similar_knowledge": r("extension-by-similarity", "two_block_knowledge"),
                    "learning_verdict": r("learning", "ranking_verdict"),
                    "several_verdict": r("several-environments", "verdict")})
        build = self.results["build"]
        out.update({k: build[k] for k in ("n_chapters", "total_minutes", "wall_minutes", "slowest", "slowest_seconds",
                                          "machine_sentence", "cache_sentence", "dates_sentence")})
        return out

    def masthead(self) -> None:
        """The title block under the title: the journal's form, what it replicates, the software and the build."""
        import yaml
        from IPython.display import HTML, display

        import robo
        citation = yaml.safe_load((paths.root() / "CITATION.cff").read_text())
        repo = launch.repository()
        authors = ", ".join(a.get("name") or f"{a.get('given-names', '')} {a.get('family-names', '')}".strip()
                            for a in citation["authors"])
        built = f"{datetime.now(timezone.utc):%Y-%m-%d}, from commit {_commit()}"
        rows = [("Authors", authors), ("A replication of", f"<em>{PAPER}</em> [1]"),
                ("Software", f'robo {robo.__version__}, <a href="{repo["url"]}">{repo["url"]}</a>, '
                             f'{citation["license"]} [2]'),
                ("Built", built), ("Review", "not yet reviewed")]
        items = "".join(f"<dt>{k}</dt><dd>{v}</dd>" for k, v in rows)
        display(HTML(f'<div class="robo-report-masthead"><p class="robo-report-journal">{JOURNAL}</p>'
                     f"<dl>{items}</dl></div>"))

    def _show(self, df: pd.DataFrame, caption: str, key: str, **kwargs) -> None:
        from IPython.display import display
        display(tables.Shown(tables.html(df, caption, key, **kwargs), tables.text(df, caption, kwargs.get("decimals"),
                                                                                  notes=kwargs.get("notes"))))

    def readings(self) -> None:
        """Table 1: every open reading with its default (the defaults of :mod:`robo.blockworld.readings`)."""
        from robo.blockworld.readings import FIELDS, default
        rows = [{"reading": f.name, "default": str(default(f.name)), "meaning": f.help,
                 "choices": ", ".join(f.choices) if f.choices else "a number"} for f in FIELDS]
        self._show(pd.DataFrame(rows), READINGS_CAPTION, "report-readings")

    def totals(self) -> None:
        """Table 2: the printed numbers by status, as the scorecard counted them."""
        from robo.book.scorecard import STATUSES
        counts = self.scorecard.status.value_counts()
        df = pd.DataFrame({"status": STATUSES, "count": [int(counts.get(s, 0)) for s in STATUSES]})
        self._show(df, "Table 2: the printed numbers by status", "report-totals", badge="status")

    def differences(self) -> None:
        """Table 3: the scorecard's rows that are not exact, with the notes that explain them."""
        from IPython.display import Markdown, display
        rows = self.scorecard[self.scorecard.status != "exact"]
        if rows.empty:
            display(Markdown("Every printed number is reproduced exactly."))
            return
        shown = rows[["section", "quantity", "published", "reproduced", "status", "note"]]
        self._show(shown, "Table 3: the printed numbers not reproduced exactly, and why", "report-differences",
                   decimals=SHOWN_DECIMALS, badge="status", notes="note")

    def figure(self, name: str, stem: str, figure: str) -> None:
        """Glue chapter ``stem``'s figure ``figure`` (its PNG) as ``name``, for ``{glue:figure}``."""
        from IPython.display import Image
        from myst_nb import glue
        path = paths.figures(stem) / f"{figure}.png"
        if not path.exists():
            raise InputError(f"report: chapter {stem} wrote no figure {figure}; run robo reproduce")
        glue(name, Image(filename=str(path)), display=False)


def counts_phrase(card: dict) -> str:
    """The abstract's count of the printed numbers by status, from the scorecard's results: the numbers not
    reproduced are named only when there are some."""
    head = (f"{card['n_exact']} are reproduced exactly at the printed precision, {card['n_close']} closely and "
            f"{card['n_differs']} differ")
    if not card["n_not_reproducible"]:
        return head + "."
    return (head.replace(" and ", ", ", 1) + f" and {card['n_not_reproducible']} cannot be reproduced, because they "
            "rest on a world whose figure is lost and was not reconstructed.")


def open() -> Report:  # noqa: A001 - reads like the notebook line
    return Report()


def _commit() -> str:
    from robo.book.reproduce import _git_commit
    return _git_commit()


def _site_config() -> dict:
    """The one-page site's configuration: the book's parsing and extensions, none of its buttons."""
    import yaml
    book = yaml.safe_load((paths.root() / "_config.yml").read_text())
    sphinx = book["sphinx"]["config"]
    return {"title": TITLE, "author": book.get("author", ""), "copyright": "", "only_build_toc_files": True,
            "exclude_patterns": ["_build", "**.ipynb_checkpoints"], "execute": {"execute_notebooks": "off"},
            "parse": book["parse"],
            "html": {"use_repository_button": False, "use_issues_button": False, "use_download_button": False,
                     "home_page_in_navbar": False},
            "launch_buttons": {"thebe": False, "binderhub_url": "", "jupyterhub_url": "", "colab_url": ""},
            "sphinx": {"config": {
                "extensions": sphinx["extensions"], "nb_render_markdown_format": "myst", "nb_merge_streams": True,
                "html_context": sphinx["html_context"], "html_static_path": ["_static"],
                "html_css_files": sphinx["html_css_files"], "html_show_sourcelink": False,
                "html_show_copyright": False, "html_last_updated_fmt": "",
                "html_theme_options": {"use_download_button": False, "use_repository_button": False,
                                       "use_fullscreen_button": False, "launch_buttons": {}},
                "suppress_warnings": sphinx["suppress_warnings"]}}}


def execute() -> Path:
    """Execute the report's notebook into ``_build/report/report.ipynb``; ``RuntimeError`` in one line if it fails."""
    import papermill
    check_executed()
    folder = paths.report_build()
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    out = folder / "report.ipynb"
    try:
        papermill.execute_notebook(str(paths.report_source()), str(out), cwd=str(paths.root()),
                                   kernel_name="python3", progress_bar=False, log_output=False,
                                   request_save_on_cell_execute=False)
    except papermill.PapermillExecutionError as e:
        raise RuntimeError(f"the report failed: {e.ename}: {e.evalue}".splitlines()[0]) from None
    return out


def site(executed: Path) -> Path:
    """Build the executed report as a one-page site beside it (warnings as errors); return its page."""
    import yaml
    folder = executed.parent
    (folder / "_static").mkdir(exist_ok=True)
    for name in _site_config()["sphinx"]["config"]["html_css_files"]:
        shutil.copy(paths.static() / name, folder / "_static" / name)
    paths.write_atomic(folder / "_config.yml", yaml.safe_dump(_site_config(), sort_keys=False, allow_unicode=True))
    paths.write_atomic(folder / "_toc.yml", yaml.safe_dump({"format": "jb-article", "root": executed.stem}))
    exe = Path(sys.executable).with_name("jupyter-book")
    done = subprocess.run([str(exe), "build", str(folder), "-W", "-n", "--keep-going"], capture_output=True, text=True)
    if done.returncode != 0:
        sys.stderr.write(done.stdout[-5000:] + done.stderr[-5000:])
        raise RuntimeError(f"jupyter-book could not build the report (exit status {done.returncode})")
    return folder / "_build" / "html" / f"{executed.stem}.html"


def build() -> Path:
    """The report as ``_build/pdf/report.pdf``, and its copy in the site when the site has been built."""
    from robo.book import pdf
    page = site(execute())
    printed = pdf.print_pdf(page, paths.report_pdf(), css=pdf.PRINT_CSS + PRINT_CSS, header=f"{JOURNAL} · {TITLE}")
    return pdf.to_site(printed, paths.site_report_pdf())
