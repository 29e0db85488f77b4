import contextlib
import fcntl
import functools
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import settings
from threadpoolctl import threadpool_limits

from robo.blockworld.simulator import SIZE, World
from robo.book import explore

settings.register_profile("robo", max_examples=40, deadline=None)
# `make mutation` (--hypothesis-profile=mutation): 10 examples, the same for every mutant, none replayed from another's
settings.register_profile("mutation", settings.get_profile("robo"), max_examples=10, derandomize=True, database=None)
settings.load_profile("robo")
threadpool_limits(1)  # the tests solve many small systems, a worker per core (pytest-xdist): one BLAS thread each

cells = st.tuples(st.integers(0, SIZE - 1), st.integers(0, SIZE - 1))
worlds = st.sets(cells, max_size=12).map(lambda s: World(tuple(s)))

REPO = Path(__file__).resolve().parents[1]
# Small parameters, so that every chapter executes in seconds (`make test`); `make book` uses the defaults. With
# live off, the performance page times nothing, so it runs beside the others.
SMALL = {"runs": "2", "max_blocks": "3", "worlds_per_count": "3", "scope": "defaults",
         "steps": "3000", "seeds": "2", "rank_seeds": "2", "tie_samples": "50",
         "family": "random:3:30:0", "three_block_sample": "30", "max_train_worlds": "4", "draws": "2",
         "restarts": "0", "resamples": "200", "selection_size": "2", "curve_family": "random:2:40:0",
         "scheduler": "synchronous", "live": "False"}


def robo_main(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """``robo ARGS`` run in this process, as the console script runs it (``robo.cli.main``), with ``env`` set
    meanwhile: its exit status, stdout and stderr, as :func:`subprocess.run` gives them, without the second or
    two a new interpreter takes to import robo. (Tests of the console script itself start one.)"""
    from robo import cli
    out, err, saved = io.StringIO(), io.StringIO(), dict(os.environ)
    os.environ.update(env or {})
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                code = cli.main(list(args))
            except SystemExit as e:  # argparse's own exits (--help, --version)
                code = e.code if isinstance(e.code, int) else 0 if e.code is None else 1
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return subprocess.CompletedProcess(["robo", *args], code, out.getvalue(), err.getvalue())


def in_project(root: Path, *args: str, env_extra=None) -> tuple[list[str], dict]:
    """The command line of `robo *args`, and how to start it in the project at ``root`` (a copy of the book's
    sources): there, with ROBO_ROOT=root and a cache of its own."""
    env = {**os.environ, "ROBO_ROOT": str(root), "ROBO_CACHE": str(root / ".cache"), **(env_extra or {})}
    return [sys.executable, "-m", "robo.cli", *args], {"cwd": root, "env": env}


def robo_in(root: Path, *args: str, env_extra=None) -> subprocess.CompletedProcess:
    """Run `robo *args` in the project at ``root`` (:func:`in_project`)."""
    argv, where = in_project(root, *args, env_extra=env_extra)
    return subprocess.run(argv, **where, capture_output=True, text=True)


def reproduce_in(root: Path, *args: str, env_extra=None) -> subprocess.CompletedProcess:
    """Run `robo reproduce` in the project at ``root`` (:func:`in_project`)."""
    return robo_in(root, "reproduce", *args, env_extra=env_extra)


def book_sources(root: Path) -> Path:
    for name in ("_config.yml", "_toc.yml", "CITATION.cff"):  # the citation: the report's title block reads it
        shutil.copy(REPO / name, root / name)
    shutil.copytree(REPO / "notebooks", root / "notebooks")
    shutil.copytree(REPO / "report", root / "report")
    shutil.copytree(REPO / "benchmarks" / "results", root / "benchmarks" / "results")  # the Performance chapter's
    (root / "book").mkdir(exist_ok=True)
    for page in (REPO / "book").iterdir():  # the book's own sources, not what a build wrote there
        if page.is_file() and page.suffix not in (".ipynb", ".csv"):
            shutil.copy(page, root / "book" / page.name)
    (root / "book" / "_static").mkdir()
    for asset in (REPO / "book" / "_static").glob("*"):  # its CSS and scripts, not the data a chapter writes there
        if asset.suffix in (".css", ".js") and asset.name != explore.FILE:
            shutil.copy(asset, root / "book" / "_static" / asset.name)
    return root


# Session fixtures too costly to build twice, and the group of the tests that use them: each group runs on one
# worker (`make test`: pytest-xdist, ``--dist loadgroup``), so each fixture is built once.
# (imported is test_layout.py's: a module's fixture, built once per worker that runs its tests)
GROUPS = {"two_block_ranking": "two-block", "rerun": "rerun", "imported": "layout"}
# The small book is built once for the whole run instead (:func:`shared`), and its tests run on every worker: the
# first test that asks for it is moved to the front, so that it is built while the other workers run the tests that
# do not need it, which come next; the tests that read it come last, the long ones (a rerun, a browser) first.
SHARED = "small_book"


@functools.cache
def _requested_in(path: Path) -> str:
    """The source of a test module, where a fixture may be asked for by name (``request.getfixturevalue``)."""
    return path.read_text()


def uses(item, fixture: str) -> bool:
    """Whether a test uses ``fixture``: as an argument, or through ``request.getfixturevalue`` in its module."""
    return (fixture in getattr(item, "fixturenames", ())
            or f'getfixturevalue("{fixture}")' in _requested_in(Path(str(item.fspath))))


# pytest's cache holds each test's seconds from the last run that ran it, to order the long readers by
DURATIONS = "robo/durations"
# Seconds of the shortest tests that need no shared fixture, kept for the very end: a worker hands its next unit
# to the other only when it starts its last, so without them a worker can finish a long reader alone while the
# other sits idle; about the longest reader's time
FILLER_SECONDS = 25.0
_seconds: dict = {}


def _scope(item) -> str:
    """What one worker runs as a unit: the test's xdist group, or the test alone."""
    group = item.get_closest_marker("xdist_group")
    return group.args[0] if group and group.args else item.nodeid


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        for fixture, group in GROUPS.items():
            if uses(item, fixture):
                item.add_marker(pytest.mark.xdist_group(group))
    readers = [item for item in items if uses(item, SHARED)]
    if readers:
        others = [item for item in items if item not in readers]
        # the long readers first (marked ``long``), so that no worker is left with one while the other waits; the
        # longest unit first, as the last run timed them (one never timed counts as the longest)
        cache = getattr(config, "cache", None)
        seconds = cache.get(DURATIONS, {}) if cache is not None else {}
        long = [item for item in readers[1:] if item.get_closest_marker("long")]
        unit = Counter()
        for item in long:
            unit[_scope(item)] += seconds.get(item.nodeid, math.inf)
        long.sort(key=lambda item: -unit[_scope(item)])
        filler = _shortest([item for item in others if _scope(item) == item.nodeid], seconds, FILLER_SECONDS)
        items[:] = (readers[:1] + [item for item in others if item not in filler] + long
                    + [item for item in readers[1:] if item not in long] + [item for item in others if item in filler])


def _shortest(items: list, seconds: dict, budget: float) -> set:
    """The shortest of the timed ``items``, as many as fit in ``budget`` seconds together."""
    chosen, total = set(), 0.0
    for item in sorted((item for item in items if item.nodeid in seconds), key=lambda item: seconds[item.nodeid]):
        total += seconds[item.nodeid]
        if total > budget:
            break
        chosen.add(item)
    return chosen


def pytest_runtest_logreport(report):
    _seconds[report.nodeid] = _seconds.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    """The run's durations, kept in pytest's cache (by the process that ran or gathered every test)."""
    cache = getattr(session.config, "cache", None)
    if cache is not None and _seconds and not hasattr(session.config, "workerinput"):
        cache.set(DURATIONS, {**cache.get(DURATIONS, {}), **_seconds})


def shared(tmp_path_factory, name: str, build) -> Path:
    """``build(folder)`` once for the whole run, whichever worker asks first; the others wait for it, then share it.

    ``build`` returns an error message, or None when it succeeded; a failed build fails every test that asks.
    """
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the run's folder, above each worker's own
    folder, outcome = base / name, base / f"{name}.outcome.json"
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not outcome.exists():
            folder.mkdir()
            outcome.write_text(json.dumps({"error": build(folder)}))
    error = json.loads(outcome.read_text())["error"]
    assert error is None, error
    return folder


@pytest.fixture(autouse=True)
def close_figures():
    """Each test's pyplot figures are closed after it (pyplot keeps them, and warns past 20)."""
    yield
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close("all")


@pytest.fixture(scope="session")
def two_block_ranking():
    """Sect. 9.3's ranking under the default readings."""
    from robo.blockworld.families import parse_family
    from robo.paper.experiments import rank
    return rank(parse_family("two-block"))


@pytest.fixture(scope="session")
def small_book(tmp_path_factory):
    """Every chapter executed with small parameters and the book built, in a scratch copy of the project, once."""
    def build(root):
        args = [a for name, value in SMALL.items() for a in ("-p", name, value)]
        done = reproduce_in(book_sources(root), *args)
        return None if done.returncode == 0 else done.stdout[-3000:] + done.stderr[-3000:]
    return shared(tmp_path_factory, "small_book", build)


def make(P, R):
    """The MDP of transition and reward arrays ``(A, n, n)`` on states 0..n-1, its actions named a0, a1, ..."""
    from robo.formalism.mdp import MDP, Environment, StateActionSpace
    P = np.asarray(P, float)
    space = StateActionSpace(P.shape[1], tuple(f"a{i}" for i in range(P.shape[0])))
    return MDP(Environment(space, np.arange(P.shape[1]), P), np.asarray(R, float))


def chain(pay_0=1.0, pay_1=2.0):
    """Three states, 0, 1 and an absorbing end 2, and three actions, take, wait and idle, all moves certain.

    Take moves to the end, paying ``pay_0`` from state 0 and ``pay_1`` from state 1; wait moves from 0 to 1 and
    from 1 to the end, paying nothing; idle stays, paying nothing. The reward is for a move from s to s':
    R(s', a, s) is not R(s, a, s'). At γ = 1/2 and with the defaults, state 0 has two optimal actions (take: 1;
    wait: γ V*(1) = 1; idle: γ V*(0) = 1/2), state 1 one (take: 2) and the end three (all 0).
    """
    P = np.zeros((3, 3, 3))
    P[0, :, 2] = 1  # take
    P[1, 0, 1] = P[1, 1, 2] = P[1, 2, 2] = 1  # wait
    P[2] = np.eye(3)  # idle
    R = np.zeros((3, 3, 3))
    R[0, 0, 2], R[0, 1, 2] = pay_0, pay_1
    return make(P, R)


def copy_of(book: Path, folder: Path) -> Path:
    """A copy of a built small book's project in ``folder``, its build aside, to run `robo reproduce` in again."""
    root = folder / "copy"
    shutil.copytree(book, root, ignore=shutil.ignore_patterns("_build"), symlinks=True)
    return root


def half_written(book: Path) -> list[str]:
    """What in ``book`` is half written: a temporary file, or a results file, page or figure that does not read
    whole."""
    import nbformat
    found = [f"temporary {p}" for p in book.rglob("*") if p.name.endswith(".tmp")]
    for path in book.rglob("*.json"):
        try:
            json.loads(path.read_text())
        except ValueError:
            found.append(f"not JSON {path}")
    for path in book.glob("*.ipynb"):
        try:
            nbformat.read(path, as_version=4)
        except Exception:  # noqa: BLE001 - whatever nbformat makes of half a notebook
            found.append(f"not a notebook {path}")
    for path in book.rglob("*.png"):
        data = path.read_bytes()
        if not (data.startswith(b"\x89PNG") and data.rstrip(b"\x00").endswith(b"IEND\xaeB`\x82")):
            found.append(f"not a whole PNG {path}")
    return found


def _written_since(folder: Path, start: float) -> bool:
    for path in folder.glob("*.png"):
        try:
            if path.stat().st_mtime > start:
                return True
        except FileNotFoundError:  # renamed into place meanwhile
            pass
    return False


# how the second run of ``rerun`` ends: its three chapters and the three pages that read every result ran, and only
# the chapter made to fail failed
FAILED = "1 of 6 chapters failed: rerun;"


@pytest.fixture(scope="session")
def rerun(small_book, tmp_path_factory):
    """A copy of the small book run again as after a crash: one-block and several-environments at gamma 0.9 (the
    latter with the small book's parameters), and the rerun chapter, made to fail. The first run is killed in the
    middle of one-block's work, once it has written a figure (and cached its ranking); the second runs to the end.

    Returns ``root``, the copy; ``done``, what the second run printed; ``midway``, whether the kill came before the
    first run ended; ``left``, what it left half written (:func:`half_written`); and ``before``, the mtimes of the
    pages that every run writes again, before the first.
    """
    import nbformat

    from robo.book.chapters import chapter
    root = copy_of(small_book, tmp_path_factory.mktemp("rerun"))
    nb = nbformat.read(root / "notebooks" / "rerun.ipynb", as_version=4)
    nb.cells.insert(3, nbformat.v4.new_code_cell('raise RuntimeError("made to fail")'))
    nbformat.write(nb, root / "notebooks" / "rerun.ipynb")
    before = {stem: (root / "book" / f"{stem}.ipynb").stat().st_mtime_ns for stem in ("one-block", "scorecard")}
    declared = {p.name for p in chapter("several-environments").parameters}
    small = [a for name, value in SMALL.items() if name in declared for a in ("-p", name, value)]
    args = ["--only", "rerun", "--only", "one-block", "--only", "several-environments", "-p", "gamma", "0.9", *small,
            "--no-build"]
    argv, where = in_project(root, "reproduce", *args)
    figures, start = root / "book" / "figures" / "one-block", time.time()
    proc = subprocess.Popen(argv, **where, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None and not _written_since(figures, start):
        time.sleep(0.05)
    midway = proc.poll() is None
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    left = half_written(root / "book")
    return SimpleNamespace(root=root, done=reproduce_in(root, *args), midway=midway, left=left, before=before)
