"""``python -m benchmarks.three_block_run [--out PATH] [--run-dir PATH] [--stop-after SECONDS]``: the full
three-block run, recorded.

Runs ``robo rank --family three-block --json`` (all 41,664 worlds, with the symmetry) in a fresh run
directory, samples the resident memory of its process tree every half second, and writes the record
the three-block chapter reads (default ``robo/data/three_block_full_run.json``) through
:func:`robo.paper.three_block.summarize_run`: wall time, cores, CPU, load average before and after.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from robo import paths
from robo.paper.three_block import COMMAND, summarize_run

from .harness import ROOT, machine_info, robo_command


def _tree_rss_mb(pid: int) -> tuple[float, float]:
    """Resident memory of ``pid`` and of it with all its descendants, in MB (from /proc)."""
    children: dict[int, list[int]] = {}
    rss: dict[int, float] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            rss[int(entry.name)] = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
            children.setdefault(int(fields[1]), []).append(int(entry.name))
        except (OSError, IndexError, ValueError):
            continue
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        total += rss.get(p, 0.0)
        todo += children.get(p, [])
    return rss.get(pid, 0.0), total


PARTIAL = "three_block_partial_run.json"


def partial_record(run_dir: Path, wall_seconds: float, info: dict) -> dict:
    """What a run stopped after ``wall_seconds`` had done: its chunks on disk out of all, the time they took
    (each chunk's own seconds, added up), and the wall time projected for the whole run at the same pace."""
    total = json.loads((run_dir / "run.json").read_text())["chunks"]
    done = sorted((run_dir / "chunks").glob("*.npz"))
    task_seconds = 0.0
    for path in done:
        with np.load(path) as chunk:
            task_seconds += float(chunk["seconds"])
    first = min((p.stat().st_mtime for p in done), default=None)
    return {"about": "A full three-block run (`" + COMMAND + "`) stopped before it finished, by "
            "`python -m benchmarks.three_block_run --stop-after`: how far it got and the wall time projected "
            "from its pace (chunks done so far over wall time so far).", "command": COMMAND,
            "date": info["date"][:10], "code": (info["commit"] or "")[:7], "cpus": info["cpu_count"],
            "cpu": info["cpu"], "load_average_start": info["load_average_start"],
            "load_average_end": list(os.getloadavg()), "wall_seconds": wall_seconds, "chunks_done": len(done),
            "chunks": total, "task_seconds": task_seconds,
            "first_chunk_after_seconds": None if first is None else first - info["started"],
            "projected_wall_seconds": wall_seconds * total / len(done) if done else None}


def run(out: Path, run_dir: Path | None = None, stop_after: float | None = None) -> dict:
    info = machine_info()
    info["started"] = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = run_dir or Path(tmp) / "run"
        args = robo_command() + COMMAND.split()[1:] + ["--run-dir", str(run_dir), "--no-progress"]
        peak = {"process": 0.0, "tree": 0.0}
        start = time.perf_counter()
        with open(Path(tmp) / "out.json", "w") as stdout:
            child = subprocess.Popen(args, stdout=stdout, cwd=ROOT, start_new_session=True)

            def sample():
                while child.poll() is None:
                    own, tree = _tree_rss_mb(child.pid)
                    peak["process"], peak["tree"] = max(peak["process"], own), max(peak["tree"], tree)
                    time.sleep(0.5)

            sampler = threading.Thread(target=sample, daemon=True)
            sampler.start()
            try:
                code = child.wait(stop_after)
            except subprocess.TimeoutExpired:
                os.killpg(child.pid, signal.SIGTERM)  # the run's own process group: the CLI and its workers
                child.wait()
                wall = time.perf_counter() - start
                sampler.join()
                record = partial_record(run_dir, wall, info)
                paths.write_atomic(out.with_name(PARTIAL), json.dumps(record, indent=1) + "\n")
                return record
            wall = time.perf_counter() - start
            sampler.join()
        if code != 0:
            raise SystemExit(f"{' '.join(args)} failed with status {code}")
        output = json.loads((Path(tmp) / "out.json").read_text())
    record = summarize_run(output, wall_seconds=wall, peak_tree_rss_mb=peak["tree"],
                           peak_process_rss_mb=peak["process"], cpus=info["cpu_count"], cpu=info["cpu"],
                           load_average_start=info["load_average_start"], load_average_end=os.getloadavg(),
                           code=(info["commit"] or "")[:7], date=info["date"][:10])
    paths.write_atomic(out, json.dumps(record, indent=1) + "\n")
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.three_block_run", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=paths.data("three_block_full_run.json"))
    parser.add_argument("--run-dir", type=Path, default=None, help="where the run keeps its chunks (default: a "
                        "temporary directory, so that nothing is reused)")
    parser.add_argument("--stop-after", type=float, default=None, metavar="SECONDS",
                        help=f"stop the run after this long and record how far it got in {PARTIAL} beside --out")
    args = parser.parse_args(argv)
    record = run(args.out, args.run_dir, args.stop_after)
    if "chunks_done" in record:
        print(f"stopped after {record['wall_seconds']:.0f} s: {record['chunks_done']} of {record['chunks']} chunks; "
              f"projected {record['projected_wall_seconds']:.0f} s in all")
        return 1
    print(f"{record['n_worlds']} worlds in {record['wall_seconds']:.0f} s on {record['cpus']} cores "
          f"({record['cpu']}), load average {record['load_average_start']} -> {record['load_average_end']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
