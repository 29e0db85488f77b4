"""``python -m benchmarks [--quick] [--only NAME,...]``: run the benchmarks, print and save their tables.

Names: two-block, two-block-symmetry, value-iteration, evaluation, scaling, roofline, kernel-scaling, memory,
end-to-end, project (default: all, in that order); ``--only roofline,kernel-scaling`` runs the kernels' part alone,
``--only end-to-end,project`` what a reader waits for.
Tables go to ``benchmarks/results/<name>.csv`` with ``machine.json`` beside them, and
the scaling plot to ``scaling.png`` and ``scaling.svg``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from . import end_to_end, suite
from .harness import RESULTS, machine_info, save_table, show, write_atomic

BENCHMARKS = {
    "two-block": ("two_block", "1. robo rank --family two-block --no-symmetry: all 2016 policies in all 2016 worlds",
                  lambda cfg, shared: suite.experiment(cfg, False, shared)),
    "two-block-symmetry": ("two_block_symmetry", "2. the same with the symmetry of the square",
                           lambda cfg, shared: suite.experiment(cfg, True, shared)),
    "value-iteration": ("value_iteration", "3. solving the 2016 realizations: robo against pymdptoolbox",
                        lambda cfg, shared: suite.value_iteration_table(cfg)),
    "evaluation": ("evaluation", "4. exact evaluation: robo's batched methods against a per-pair loop",
                   suite.evaluation_table),
    "scaling": ("scaling", "5. how the cost grows with the family", suite.scaling_table),
    "roofline": ("roofline", "6. the exact kernels against the machine's limit: GFLOP/s, pairs/s, side by side",
                 suite.roofline_table),
    "kernel-scaling": ("kernel_scaling", "7. the compiled kernel's cost with the pairs and with the states",
                       suite.kernel_scaling_table),
    "memory": ("memory", "peak memory (RSS) of the two-block CLI and of the three-block building blocks",
               suite.memory_table),
    "end-to-end": ("end_to_end", "the commands of the goals, end to end, and the two-block ranking stage by stage",
                   end_to_end.end_to_end_table),
    "project": ("project", "the book and the tests from a fresh clone", end_to_end.project_table),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small samples, one repeat: a smoke run")
    parser.add_argument("--only", default=",".join(BENCHMARKS), help="comma-separated names (default: all)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="directory for the tables (default: %(default)s)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        parser.error(f"unknown benchmark {unknown[0]!r}: use {', '.join(BENCHMARKS)}")
    cfg, shared, info = suite.Config(args.quick), {}, machine_info()
    info.update(quick=args.quick, benchmarks=names, seconds={})
    print(f"robo benchmarks on {info['cpu_count']} cores ({info['cpu']}), load average {info['load_average_start']}")
    for name in names:
        stem, title, fn = BENCHMARKS[name]
        t = time.perf_counter()
        table = fn(cfg, shared)
        info["seconds"][name] = round(time.perf_counter() - t, 1)
        show(title, table)
        save_table(stem, table, args.out)
        if name == "scaling":
            _plot(table, args.out)
    for key, value in shared.items():
        if key.startswith("check-"):
            info[key] = value
    info["load_average_end"] = os.getloadavg()
    # runs of some benchmarks only update their entries: each table keeps the record of the run that made it
    path = args.out / "machine.json"
    record = json.loads(path.read_text()) if path.exists() else {}
    runs = record.get("runs", {})
    # each run names its machine too: runs of some benchmarks may come from another machine than the rest
    runs.update({name: {k: info[k] for k in ("date", "commit", "quick", "load_average_start", "load_average_end",
                                             "cpu", "cpu_count")}
                 | {"seconds": info["seconds"][name]} for name in names})
    checks = {k: v for k, v in {**record, **info}.items() if k.startswith("check-")}
    machine = {k: v for k, v in info.items()
               if k not in ("seconds", "benchmarks", "quick") and not k.startswith("check-")
               and not k.startswith("load_average") and k not in ("date", "commit")}
    write_atomic(path, json.dumps({"machine": machine, "runs": runs, **checks}, indent=2) + "\n")
    print(f"\nwrote {', '.join(BENCHMARKS[n][0] + '.csv' for n in names)} and machine.json to {args.out}")
    return 0


def _plot(table, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robo.book.plots import scaling
    ax = scaling(table)
    ax.set_title("robo rank: seconds per stage")
    for ext in ("png", "svg"):
        write_atomic(out / f"scaling.{ext}", lambda f, ext=ext: ax.figure.savefig(
            f, format=ext, dpi=150, bbox_inches="tight", metadata={"Date": None} if ext == "svg" else None))
    plt.close(ax.figure)


if __name__ == "__main__":
    sys.exit(main())
