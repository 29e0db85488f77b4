"""What a reader waits for (benchmarks ``end-to-end`` and ``project``).

``end-to-end``: the CLI commands of the performance goals, each in a fresh process (start included) with its
peak RSS, and the two-block ranking stage by stage in a fresh interpreter: the imports, planning, observing
and training, and the cross-evaluation twice (the first call also loads the compiled kernel from numba's
cache), with the symmetry and without, so that what bounds the commands is measured, not guessed.

``project``: from a fresh clone of the current commit, with this environment's packages: every chapter
executed and the book built (``robo reproduce``, what ``make book`` runs), then the tests as ``make test``
runs them (``pytest -n auto --dist loadgroup``, the small book included).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from .harness import ROOT, robo_command, run_process, run_python

COMMANDS = (  # (arguments, the goal's limit in seconds, repeats of a full run)
    (["rank", "--family", "two-block", "--json"], 2.0, 3),
    (["rank", "--family", "two-block", "--no-symmetry", "--json"], 10.0, 1),
    (["generalize", "0,3", "3,5", "--family", "two-block", "--json"], 2.0, 3),
    (["generalize", "1,1", "2,5", "6,3", "--family", "three-block", "--json"], 10.0, 1),
)

STAGES = """
import json, time
t = [time.perf_counter()]
from robo.blockworld.families import parse_family
from robo.paper import experiments
t.append(time.perf_counter())
trained = experiments.trained_family(parse_family("{family}"), use_symmetry={symmetry})
t.append(time.perf_counter())
trained.utilities()
t.append(time.perf_counter())
table = trained.table()
t.append(time.perf_counter())
print(json.dumps([b - a for a, b in zip(t, t[1:])]))
"""
STAGE_NAMES = ("imports (robo, numpy, scipy, pandas)", "plan, observe and train",
               "cross-evaluation, first call (the compiled kernel loaded from numba's cache)",
               "cross-evaluation again, and the ranking table")


def end_to_end_table(cfg, shared: dict) -> pd.DataFrame:
    """One row per command (median wall seconds, peak RSS, goal), then the two-block ranking's stages."""
    rows = []
    for args, limit, repeats in COMMANDS:
        runs = [run_process(robo_command() + args) for _ in range(cfg.pick(repeats, 1))]
        seconds = sorted(r.seconds for r in runs)[len(runs) // 2]
        rows.append({"what": "robo " + " ".join(args), "kind": "command", "seconds": seconds,
                     "repeats": len(runs), "peak_rss_mb": max(r.peak_rss_mb for r in runs), "goal_s": limit})
    for symmetry in (True, False):
        run = run_python(STAGES.replace("{family}", cfg.family).replace("{symmetry}", str(symmetry)))
        ranking = f"{cfg.family} ranking" + ("" if symmetry else " without the symmetry")
        for name, seconds in zip(STAGE_NAMES, json.loads(run.stdout)):
            rows.append({"what": f"{name}: {ranking}, in one fresh interpreter", "kind": "stage",
                         "seconds": seconds, "repeats": 1, "peak_rss_mb": run.peak_rss_mb})
    return pd.DataFrame(rows)


def _timed(args: list[str], cwd: Path, env: dict) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    return time.perf_counter() - start, done


def project_table(cfg, shared: dict) -> pd.DataFrame:
    """From a fresh clone of HEAD: ``robo reproduce`` (the book), the small book the tests build, and the tests;
    wall seconds and the load before and after (``kind`` ``run``), each chapter of the book (``chapter``) and
    the tests' slowest steps (``test``)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "robo"
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True,
                                text=True, check=True).stdout.strip()
        sys.path.insert(0, str(clone / "tests"))
        import conftest  # the small book's sources and parameters, as the tests set them
        small = [a for name, value in conftest.SMALL.items() for a in ("-p", name, value)]
        steps = [("book", "the book: every chapter executed, then built (robo reproduce, as make book runs it)",
                  ["reproduce"], 300.0),
                 ("small book", "the small book the tests build (robo reproduce with the tests' parameters)",
                  ["reproduce", *small], None),
                 ("tests", "the tests (pytest -n auto --dist loadgroup, as make test runs them)", None, 150.0)]
        for name, what, args, limit in steps if not cfg.quick else steps[:1]:
            root = clone
            if name == "small book":
                root = Path(tmp) / "small"
                root.mkdir()
                conftest.book_sources(root)
            env = {**os.environ, "ROBO_ROOT": str(root), "ROBO_CACHE": str(root / ".cache"), "PYTHONPATH": str(clone)}
            command = ([sys.executable, "-m", "robo.cli", *args] if args else
                       [sys.executable, "-m", "pytest", "-n", "auto", "--dist", "loadgroup", "-q", "-p",
                        "no:cacheprovider", "--durations=12"])
            load = os.getloadavg()[0]
            seconds, done = _timed(command, root, env)
            if done.returncode != 0:
                raise RuntimeError(f"{what} failed: {(done.stdout + done.stderr).strip()[-800:]}")
            rows.append({"kind": "run", "name": name, "what": what, "seconds": seconds, "goal_s": limit,
                         "commit": commit, "load_average_start": load, "load_average_end": os.getloadavg()[0],
                         "summary": done.stdout.strip().splitlines()[-1] if name == "tests" else ""})
            if name == "tests":  # the slowest steps, as pytest --durations lists them
                for line in done.stdout.splitlines():
                    parts = line.split(maxsplit=2)
                    if len(parts) == 3 and parts[0].endswith("s") and parts[1] in ("setup", "call", "teardown"):
                        rows.append({"kind": "test", "name": parts[2], "what": f"{parts[1]} of {parts[2]}",
                                     "seconds": float(parts[0][:-1]), "commit": commit})
            chapters = root / "book" / "tables" / "build" / "chapters.csv"
            if name == "book" and chapters.exists():
                for row in pd.read_csv(chapters).itertuples():
                    rows.append({"kind": "chapter", "name": row.chapter, "what": f"chapter {row.chapter} of the book",
                                 "seconds": row.seconds, "commit": commit})
    return pd.DataFrame(rows)
