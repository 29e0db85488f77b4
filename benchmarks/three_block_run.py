"""``python -m benchmarks.three_block_run [--out PATH] [--run-dir PATH]``: the full three-block run, recorded.

Runs ``robo rank --family three-block --json`` (all 41,664 worlds, with the symmetry) in a fresh run
directory, samples the resident memory of its process tree every half second, and writes the record
the three-block chapter reads (default ``robo/data/three_block_full_run.json``) through
:func:`robo.paper.three_block.summarize_run`: wall time, cores, CPU, load average before and after.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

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


def run(out: Path, run_dir: Path | None = None) -> dict:
    info = machine_info()
    with tempfile.TemporaryDirectory() as tmp:
        args = robo_command() + COMMAND.split()[1:] + ["--run-dir", str(run_dir or Path(tmp) / "run"), "--no-progress"]
        peak = {"process": 0.0, "tree": 0.0}
        start = time.perf_counter()
        with open(Path(tmp) / "out.json", "w") as stdout:
            child = subprocess.Popen(args, stdout=stdout, cwd=ROOT)

            def sample():
                while child.poll() is None:
                    own, tree = _tree_rss_mb(child.pid)
                    peak["process"], peak["tree"] = max(peak["process"], own), max(peak["tree"], tree)
                    time.sleep(0.5)

            sampler = threading.Thread(target=sample, daemon=True)
            sampler.start()
            code = child.wait()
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
    args = parser.parse_args(argv)
    record = run(args.out, args.run_dir)
    print(f"{record['n_worlds']} worlds in {record['wall_seconds']:.0f} s on {record['cpus']} cores "
          f"({record['cpu']}), load average {record['load_average_start']} -> {record['load_average_end']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
