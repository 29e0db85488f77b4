"""``robo reproduce``: papermill executes the chapters, then Jupyter Book assembles them.

Each chapter ``notebooks/<stem>.ipynb`` is executed into ``book/<stem>.ipynb``
(written only when it succeeds), with its provenance appended: parameters and
run time from papermill's metadata, package versions and the git commit (also
kept in the notebook's metadata, under ``robo``, with the machine it ran on), and
the box "Run this chapter" (:mod:`robo.book.launch`) after its opening. The
scorecard, the landing page and the build page read the other chapters' results,
so they run last, every time.
"""
from __future__ import annotations

import ast
import contextlib
import functools
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from robo import paths
from robo.book import kernels, launch, parameters_cell
from robo.book.chapters import CHAPTERS
from robo.book.chapters import chapter as chapter_spec
from robo.errors import InputError

# The pages that read the others' results or records: they always run, after every chapter they read.
LAST = ("scorecard", "intro", "build")
PACKAGES = ("robo", "numpy", "scipy", "pandas", "matplotlib", "papermill", "jupyter-book", "myst-nb")


class ChapterFailed(RuntimeError):
    """A chapter raised while executing."""


def parse_value(text: str):
    """``-p`` values: Python literals where they parse (numbers, True), else the text itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def plan(only=None, overrides=None) -> list[tuple[str, dict]]:
    """The chapters to run, each with its checked parameter overrides. Raises ValueError on bad input.

    The scorecard and the landing page read every chapter's results, and the build page how every chapter ran,
    so they always run last, in that order; a chapter that has no results yet runs too, with its defaults
    (overrides reach only the chosen ones).
    """
    overrides = dict(overrides or {})
    stems = [c.stem for c in CHAPTERS]
    chosen = list(dict.fromkeys(only)) if only else stems
    for stem in chosen:
        chapter_spec(stem)
    for name in overrides:
        if not any(name in c.defaults for c in CHAPTERS if c.stem in chosen):
            declared = sorted({p for c in CHAPTERS if c.stem in chosen for p in c.defaults})
            raise InputError(f"no chosen chapter declares parameter {name!r}; they declare: {', '.join(declared)}")
    missing = [s for s in stems if s not in chosen and not paths.results(s).exists()]
    last = [s for s in LAST if s not in chosen]
    out = []
    for stem in sorted(dict.fromkeys(chosen + missing + last), key=stems.index):
        spec = chapter_spec(stem)
        params = {}
        for name, value in overrides.items():
            if name in spec.defaults and stem in chosen:
                params[name] = spec.parameter(name).check(parse_value(value) if isinstance(value, str) else value)
        out.append((stem, params))
    return out


def _git_commit() -> str:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=paths.root(), capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=paths.root(),
                               capture_output=True, text=True).stdout.strip()
        return commit + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _versions() -> dict:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def provenance_cell(nb, commit: str, versions: dict):
    """A Markdown cell recording how the page was made, from papermill's metadata."""
    import nbformat
    meta = nb.metadata.get("papermill", {})
    params = meta.get("parameters", {})
    spec = chapter_spec(Path(meta.get("input_path", "x")).stem)
    values = {**spec.defaults, **params}
    lines = ["## Provenance", "",
             f"Executed by papermill {meta.get('version', '?')} on "
             f"{meta.get('start_time', '?')[:19].replace('T', ' ')} UTC, "
             f"in {meta.get('duration', 0):.1f} s, from git commit `{commit}`.", "",
             "| parameter | value | |", "|---|---|---|"]
    lines += [f"| `{k}` | `{v!r}` | {'set' if k in params else 'default'} |" for k, v in values.items()]
    lines += ["", "| package | version |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in versions.items()]
    return nbformat.v4.new_markdown_cell("\n".join(lines), metadata={"tags": ["provenance"]})


def execute(stem: str, params: dict, commit: str, versions: dict, progress: bool = False,
            machine: dict | None = None, kernel_server: str | None = None) -> Path:
    """Execute one chapter into ``book/<stem>.ipynb``; raise ChapterFailed with its one-line error.

    With ``kernel_server``, the address of a :func:`robo.book.kernels.server`, its kernel is forked from it.

    The chapter runs in a scratch folder outside ``book/`` and its page is moved into place only when it
    succeeds, so a run that is killed leaves no half-written page. When it fails, its executed notebook
    (up to and including the failing cell, with the traceback) is kept as ``_build/reports/<stem>.ipynb``
    and the traceback as ``_build/reports/<stem>.log``.
    """
    import nbformat
    import papermill
    source = paths.notebooks() / f"{stem}.ipynb"
    target = paths.book() / f"{stem}.ipynb"
    target.parent.mkdir(parents=True, exist_ok=True)
    paths.scratch().mkdir(parents=True, exist_ok=True)
    for old in (paths.reports() / f"{stem}.ipynb", paths.reports() / f"{stem}.log"):
        old.unlink(missing_ok=True)  # a report is of the last run only
    forked = {"kernel_manager_class": kernels.manager(kernel_server)} if kernel_server else {}
    with tempfile.TemporaryDirectory(dir=paths.scratch()) as tmp:
        out = Path(tmp) / target.name
        try:
            papermill.execute_notebook(str(source), str(out), parameters=params, cwd=str(paths.book()),
                                       kernel_name="python3", progress_bar=progress, log_output=False,
                                       request_save_on_cell_execute=False, **forked)  # written once, at the end
        except papermill.PapermillExecutionError as e:
            _report(stem, out, e)
            raise ChapterFailed(f"chapter {stem} failed: {e.ename}: {e.evalue}".splitlines()[0]) from None
        nb = nbformat.read(out, as_version=4)
        nb.metadata["robo"] = {"commit": commit}  # beside papermill's record, for the build page
        if machine is not None:
            nb.metadata["robo"]["machine"] = machine
        for cell in nb.cells:  # papermill's cell of the parameters set is folded, like the parameters cell
            tags = cell.metadata.setdefault("tags", [])
            if "injected-parameters" in tags and "hide-input" not in tags:
                tags.append("hide-input")
        launch.add_to(nb, chapter_spec(stem))
        nb.cells.append(provenance_cell(nb, commit, versions))
        nbformat.write(nb, out)
        os.replace(out, target)
    return target


def _report(stem: str, executed: Path, error) -> None:
    """Keep a failed chapter's executed notebook and its traceback under ``_build/reports``."""
    folder = paths.reports()
    if executed.exists():
        paths.write_atomic(folder / f"{stem}.ipynb", executed.read_bytes())
    trace = "\n".join(getattr(error, "traceback", None) or [])
    text = f"chapter {stem} failed: {error.ename}: {error.evalue}\n\n{_plain_text(trace)}\n"
    paths.write_atomic(folder / f"{stem}.log", text)


def _plain_text(text: str) -> str:
    """``text`` without the terminal's colour codes."""
    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def build() -> int:
    """Jupyter Book, warnings as errors; it never executes notebooks (see ``_config.yml``)."""
    exe = Path(sys.executable).with_name("jupyter-book")
    shutil.rmtree(paths.html(), ignore_errors=True)  # no stale pages survive
    return subprocess.run([str(exe), "build", str(paths.root()), "-W", "-n", "--keep-going"]).returncode


def reproduce(only=None, overrides=None, build_book: bool = True, jobs: int | None = None,
              fresh_kernels: bool = False) -> int:
    """Run the plan with a progress bar, then build the book. Returns an exit status.

    Each chapter's kernel is forked from one server that has imported what the chapters import
    (:mod:`robo.book.kernels`), or, with ``fresh_kernels`` (or where forking is not possible), started anew.

    ``jobs`` chapters execute at once (default: one per core), each in its own process; a chapter starts
    once the chapters it reads (:attr:`robo.book.chapters.ChapterSpec.after`) have finished, and one that
    times itself (:meth:`robo.book.chapters.ChapterSpec.runs_alone`) runs with no other. A failing chapter
    does not stop the others: every chapter runs, the failures are reported (``_build/reports``), and
    :class:`ChapterFailed` names every chapter that failed. The book is built only when every chapter succeeded.
    """
    from tqdm import tqdm
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise InputError(f"jobs must be a positive integer (chapters executed at once), got {jobs!r}")
    steps = plan(only, overrides)
    chosen = {stem for stem, _ in steps}
    missing = [c.stem for c in CHAPTERS if c.stem not in chosen and not (paths.book() / f"{c.stem}.ipynb").exists()]
    if build_book and missing:  # the book needs every page: run the others once, with their defaults
        print(f"robo: also executing {', '.join(missing)} with defaults, which have not run yet", file=sys.stderr)
        stems = [c.stem for c in CHAPTERS]
        steps = sorted(steps + [(s, {}) for s in missing], key=lambda sp: stems.index(sp[0]))
    shutil.rmtree(paths.scratch(), ignore_errors=True)  # what a killed run left behind
    for stem, _ in steps:  # each notebook's parameters cell, from its chapter's declaration
        parameters_cell.write(chapter_spec(stem))
    from robo.engine.distributed import machine
    commit, versions = _git_commit(), _versions()
    failed = []
    bar = tqdm(total=len(steps), desc="chapters", unit="chapter")

    def done(stem: str, error: ChapterFailed | None) -> None:
        if error is not None:
            failed.append(stem)
            tqdm.write(f"robo: {error}", file=sys.stderr)
        bar.update()

    notebooks = [paths.notebooks() / f"{stem}.ipynb" for stem, _ in steps]
    with contextlib.nullcontext() if fresh_kernels else kernels.server(notebooks, paths.scratch()) as server:
        run = functools.partial(execute, commit=commit, versions=versions, machine=machine(), kernel_server=server)
        schedule(steps, run, done, jobs or os.cpu_count() or 1)
    bar.close()
    if failed:
        order = [stem for stem, _ in steps]
        names = ", ".join(sorted(failed, key=order.index))
        raise ChapterFailed(f"{len(failed)} of {len(steps)} chapters failed: {names}; "
                            f"their executed notebooks and tracebacks are in {paths.reports()}")
    return build() if build_book else 0


def schedule(steps: list[tuple[str, dict]], run, done, jobs: int) -> None:
    """``run(stem, params)`` for every step, ``jobs`` at a time in worker processes (in this one when ``jobs``
    is 1), in order as far as :func:`waits_for` allows, the chapters that others read first;
    ``done(stem, error)`` as each finishes, where ``error`` is the :class:`ChapterFailed` it raised or None."""
    if jobs == 1:
        for stem, params in steps:
            try:
                run(stem, params)
                done(stem, None)
            except ChapterFailed as e:
                done(stem, e)
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    stems = [stem for stem, _ in steps]
    readers = {stem: sum(stem in chapter_spec(s).after for s in stems) for stem in stems}
    # the chapters others wait for first (they lie on the longest path), then in order
    pending, running, finished = sorted(steps, key=lambda step: -readers[step[0]]), {}, set()
    params_of = dict(steps)
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        while pending or running:
            for stem, params in list(pending):
                if len(running) >= jobs:
                    break
                if waits_for(stem, stems, finished, running, params_of):
                    continue
                running[pool.submit(run, stem, params)] = stem
                pending.remove((stem, params))
                if chapter_spec(stem).runs_alone(params):
                    break
            ready, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in ready:
                stem = running.pop(future)
                finished.add(stem)
                error = future.exception()
                if error is not None and not isinstance(error, ChapterFailed):
                    raise error
                done(stem, error)


def waits_for(stem: str, stems: list[str], finished: set, running: dict, params: dict | None = None) -> bool:
    """Whether ``stem`` must wait: for a chapter it reads (``after``, or every earlier step for the pages of
    :data:`LAST`) that has not finished, or because it or a running chapter must run alone (with its
    parameters among ``params``, by stem; the defaults where none are given)."""
    spec = chapter_spec(stem)
    earlier = stems[:stems.index(stem)]
    reads = earlier if stem in LAST else [s for s in spec.after if s in earlier]
    if any(s not in finished for s in reads):
        return True
    params = params or {}
    alone = [chapter_spec(s).runs_alone(params.get(s, {})) for s in (stem, *running.values())]
    return bool(running) and any(alone)
