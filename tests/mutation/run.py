"""`make mutation`: mutmut over the core from scratch, recorded in tests/mutation/results.json.

The scope and the test files are mutmut's configuration (``[tool.mutmut]`` in pyproject.toml). The record
holds the counts (overall and by module), the wall and CPU time of the run, the machine and its load, and
every survivor; each survivor should be listed once in equivalents.md, as equivalent or as alive (a
behaviour differs, no cheap test yet), and the record names any that is not, or is listed twice or without
surviving. ``--keep`` reuses the results of an earlier run in mutants/ (only what changed is tested again):
for working on the tests, not for the record. ``--relist`` runs nothing: it checks the record's survivors
against equivalents.md again, after an edit of that list. ``--retest NAME ...`` tests the named mutants of
the recorded run again (after a test was added for them) and updates the record's
counts, saying which mutants were tested again and how long that took.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from importlib.metadata import version
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RECORD = HERE / "results.json"
EQUIVALENTS = HERE / "equivalents.md"
# A mutant's status from the exit code of the process that ran its tests. mutmut calls 255 a timeout too, but
# its workers exit with 255 when running the tests raised (say, a test id pytest cannot find): the mutant was
# not judged, so here it is "crashed", alive. A mutant stopped for running out of time (SIGXCPU, then SIGKILL
# a second later) is caught, like a killed one; so is one whose tests die of a segfault (SIGSEGV: the mutant made a
# compiled kernel index outside its arrays, which a test that fails first would also have caught).
STATUS = {0: "survived", 1: "killed", 3: "killed", 5: "no tests", 33: "no tests", 34: "skipped", 37: "type check",
          -24: "timeout", 24: "timeout", 152: "timeout", -9: "timeout", -11: "segfault", 255: "crashed",
          -1: "crashed"}
CAUGHT = ("killed", "timeout", "segfault")


def cpu_model() -> str:
    info = Path("/proc/cpuinfo")
    lines = info.read_text().splitlines() if info.exists() else []
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")),
                platform.processor())


SECTIONS = ("Equivalent", "Alive")


def listed(path: Path = EQUIVALENTS) -> dict[str, list[str]]:
    """The mutant names of equivalents.md by section (``## Equivalent``, ``## Alive``, or another heading, or
    ``""`` before the first): each list item starts with one, in backticks."""
    sections: dict[str, list[str]] = {name: [] for name in SECTIONS}
    current = ""
    for line in (path.read_text().splitlines() if path.exists() else []):
        if line.startswith("## "):
            current = line[3:].strip()
        elif found := re.match(r"- `([^`]+)`", line):
            sections.setdefault(current, []).append(found[1])
    return sections


def results(mutants: Path) -> dict[str, str]:
    """Every mutant's status, by mutant name, from mutmut's metadata in ``mutants``."""
    status = {}
    for meta in sorted(mutants.rglob("*.py.meta")):
        for name, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            status[name] = "not checked" if code is None else STATUS.get(code, f"exit {code}")
    return status


def listing(survivors: list[str]) -> dict:
    """How the survivors compare with equivalents.md: each should be listed once, as equivalent or as alive."""
    sections = listed()
    names = [n for section in SECTIONS for n in sections[section]]
    return {"equivalent_listed": len(set(sections["Equivalent"]) & set(survivors)),
            "alive_listed": len(set(sections["Alive"]) & set(survivors)),
            "survivors_not_listed": [n for n in survivors if n not in names],
            "listed_twice": sorted({n for n in names if names.count(n) > 1}),
            "listed_outside_sections": sorted({n for k, v in sections.items() if k not in SECTIONS for n in v}),
            "listed_not_surviving": sorted(set(names) - set(survivors))}


def module_of(name: str) -> str:
    return name.split(".x", 1)[0] if ".x" in name else name.rsplit(".", 1)[0]


def summary(status: dict[str, str]) -> dict:
    counts = Counter(status.values())
    caught = sum(counts[c] for c in CAUGHT)
    by_module = {}
    for module in sorted({module_of(n) for n in status}):
        c = Counter(s for n, s in status.items() if module_of(n) == module)
        by_module[module] = {"total": sum(c.values()), "caught": sum(c[x] for x in CAUGHT), **dict(sorted(c.items()))}
    return {"total": len(status), "killed": counts["killed"], "timeout": counts["timeout"],
            "segfault": counts["segfault"], "survived": counts["survived"], "untested": counts["no tests"],
            "other": {k: v for k, v in counts.items() if k not in (*CAUGHT, "survived", "no tests")},
            "caught": caught, "percent_caught": round(100 * caught / max(len(status), 1), 1),
            "by_module": by_module}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", action="store_true", help="reuse mutants/ of an earlier run (not for the record)")
    parser.add_argument("--out", type=Path, default=RECORD, help="where to write the record")
    parser.add_argument("--relist", action="store_true", help="only check the record's survivors against the list")
    parser.add_argument("--retest", nargs="+", metavar="NAME", help="test these mutants of the recorded run again")
    args = parser.parse_args(argv)
    mutmut = Path(sys.executable).parent / "mutmut"
    if args.retest:
        record = json.loads(args.out.read_text())
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
        start, before = time.perf_counter(), os.times()
        if subprocess.run([str(mutmut), "run", *args.retest], cwd=ROOT).returncode != 0:
            print("mutmut run failed", file=sys.stderr)
            return 1
        wall, after = time.perf_counter() - start, os.times()
        status = results(ROOT / "mutants")
        survivors = sorted(n for n, s in status.items() if s not in CAUGHT)
        record.update(**summary(status), **listing(survivors), survivors=survivors)
        record.setdefault("retested", []).append({
            "commit": commit.stdout.strip(), "mutants": args.retest, "now": {n: status[n] for n in args.retest},
            "wall_seconds": round(wall, 1),
            "cpu_seconds": round(after.children_user + after.children_system
                                 - before.children_user - before.children_system, 1)})
        args.out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"{record['caught']} of {record['total']} mutants caught ({record['percent_caught']}%); retested: "
              + ", ".join(f"{n} {status[n]}" for n in args.retest))
        return 0
    if args.relist:
        record = json.loads(args.out.read_text())
        record.update(listing(record["survivors"]))
        args.out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"{record['equivalent_listed']} survivors listed as equivalent, {record['alive_listed']} as alive, "
              f"{len(record['survivors_not_listed'])} not; {len(record['listed_not_surviving'])} listed do not "
              f"survive, {len(record['listed_twice'])} listed twice, {len(record['listed_outside_sections'])} "
              "outside a section")
        return 0
    mutants = ROOT / "mutants"
    if not args.keep:
        shutil.rmtree(mutants, ignore_errors=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "robo", "tests", "pyproject.toml"],
                           capture_output=True, text=True, cwd=ROOT).stdout.strip()
    load_start, start, before = os.getloadavg(), time.perf_counter(), os.times()
    done = subprocess.run([str(mutmut), "run"], cwd=ROOT)
    wall, after, load_end = time.perf_counter() - start, os.times(), os.getloadavg()
    if done.returncode != 0:
        print(f"mutmut run failed (exit {done.returncode})", file=sys.stderr)
        return 1
    status = results(mutants)
    survivors = sorted(n for n, s in status.items() if s not in CAUGHT)
    record = {
        "date": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "commit": commit.stdout.strip() + ("+changes" if dirty else ""), "fresh": not args.keep,
        "mutmut": version("mutmut"), "cpu": cpu_model(), "cpu_count": os.cpu_count(),
        "wall_seconds": round(wall, 1),
        "cpu_seconds": round(after.children_user + after.children_system
                             - before.children_user - before.children_system, 1),
        "load_average_start": [round(x, 2) for x in load_start], "load_average_end": [round(x, 2) for x in load_end],
        **summary(status), **listing(survivors), "survivors": survivors,
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"\n{record['caught']} of {record['total']} mutants caught ({record['percent_caught']}%: "
          f"{record['killed']} killed, {record['timeout']} timed out; {record['survived']} survived, "
          f"{record['untested']} untested) in {record['wall_seconds']:.0f} s, {record['cpu_seconds']:.0f} s CPU, "
          f"on {record['cpu_count']} x {record['cpu']}; {record['equivalent_listed']} survivors listed as "
          f"equivalent, {record['alive_listed']} as alive, {len(record['survivors_not_listed'])} not. "
          f"Record: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
