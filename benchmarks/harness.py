"""Timing, process and output helpers shared by the benchmarks."""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from robo.paths import write_atomic

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Timing:
    median: float
    times: list
    result: object

    @property
    def repeats(self) -> int:
        return len(self.times)


def measure(fn, repeats: int = 1) -> Timing:
    """Run ``fn()`` ``repeats`` times; the median wall time and the last result."""
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return Timing(float(np.median(times)), times, result)


def robo_command() -> list[str]:
    """The installed ``robo`` console script next to this interpreter, else ``python -m robo.cli``."""
    script = Path(sys.executable).parent / "robo"
    return [str(script)] if script.exists() else [sys.executable, "-m", "robo.cli"]


@dataclass
class ProcessRun:
    seconds: float
    peak_rss_mb: float
    stdout: str


# A small launcher runs each measured command and reports the time and peak RSS of its child.
# (On Linux a child's ru_maxrss counts its parent's RSS at fork, so the benchmark process, which
# holds large arrays, must not fork the measured command itself.)
_LAUNCHER = """
import json, resource, subprocess, sys, time
t = time.perf_counter()
code = subprocess.run(sys.argv[2:]).returncode
seconds = time.perf_counter() - t
with open(sys.argv[1], "w") as f:
    json.dump({"seconds": seconds, "code": code, "kb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}, f)
"""


def run_process(args: list[str]) -> ProcessRun:
    """Run a command to completion: its wall time (process start included) and its peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        stats, out, err = (Path(tmp) / name for name in ("stats.json", "out", "err"))
        with open(out, "w") as o, open(err, "w") as e:
            subprocess.run([sys.executable, "-c", _LAUNCHER, str(stats)] + args, stdout=o, stderr=e, cwd=ROOT,
                           check=False)
        result = json.loads(stats.read_text())
        stdout, stderr = out.read_text(), err.read_text()
    if result["code"] != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {stderr.strip()[-500:]}")
    return ProcessRun(result["seconds"], result["kb"] / 1024, stdout)


def run_python(code: str) -> ProcessRun:
    """Run a Python snippet in a fresh interpreter (nice'd like the rest): wall time and peak RSS."""
    return run_process([sys.executable, "-c", code])


def machine_info() -> dict:
    import scipy
    from threadpoolctl import threadpool_info
    try:
        from importlib.metadata import version

        import mdptoolbox  # noqa: F401
        toolbox = version("pymdptoolbox")
    except ImportError:
        toolbox = None
    cpu = platform.processor()
    if Path("/proc/cpuinfo").exists():
        cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                    if line.startswith("model name")), cpu)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        commit = None
    return {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"), "cpu_count": os.cpu_count(),
            "cpu": cpu, "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "pandas": pd.__version__, "pymdptoolbox": toolbox, "platform": platform.platform(), "commit": commit,
            "blas": [{k: d.get(k) for k in ("internal_api", "version", "num_threads", "architecture")}
                     for d in threadpool_info()],
            "load_average_start": os.getloadavg()}


def save_table(name: str, table: pd.DataFrame, directory: Path = RESULTS) -> Path:
    path = directory / f"{name}.csv"
    write_atomic(path, table.to_csv(index=False, float_format="%.6g"))
    return path


def show(title: str, table: pd.DataFrame) -> None:
    print(f"\n== {title} ==")
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.max_colwidth", 70):
        print(table.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    sys.stdout.flush()
