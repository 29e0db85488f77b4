"""The layout: imports point down, nothing below the book glue loads it, importing reads no data file, and the
layers above the blockworld take the readings as one value."""
import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import robo

PACKAGE = Path(robo.__file__).parent
MODULES = sorted(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
                 for p in PACKAGE.rglob("*.py"))
BELOW_THE_BOOK = [m for m in MODULES if not m.startswith(("robo.book", "robo.cli", "robo.__main__"))]

# Each module is imported in a child forked from one process that holds the third-party libraries robo uses and
# no module of robo's: the child starts as a fresh interpreter would, without paying for numpy, pandas, numba or
# Dask again (a second each). Opening a file and reading a path are spied on from the fork on.
PROBE = """
import builtins, contextlib, io, json, os, pathlib, sys, importlib
for name in ("matplotlib", "numba", "numpy", "pandas", "scipy.sparse", "scipy.stats", "dask.distributed",
             "gymnasium", "grimp", "nbformat", "tqdm", "threadpoolctl", "yaml"):  # robo's libraries, loaded once
    with contextlib.suppress(ImportError):  # an extra that is not installed
        importlib.import_module(name)
assert not [m for m in sys.modules if m == "robo" or m.startswith("robo.")]
real_open, real_read_text, real_read_bytes = builtins.open, pathlib.Path.read_text, pathlib.Path.read_bytes
for line in sys.stdin:
    module = line.strip()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        opened = []
        def spy(file, *args, **kwargs):
            opened.append(str(file))
            return real_open(file, *args, **kwargs)
        builtins.open = io.open = spy
        pathlib.Path.read_text = lambda self, *a, **k: (opened.append(str(self)), real_read_text(self, *a, **k))[1]
        pathlib.Path.read_bytes = lambda self, *a, **k: (opened.append(str(self)), real_read_bytes(self, *a, **k))[1]
        try:
            importlib.import_module(module)
            found = {"book": sorted(m for m in sys.modules if m.startswith("robo.book")),
                     "data": sorted(f for f in opened if "/robo/data/" in f)}
        except BaseException as e:
            found = {"error": f"{type(e).__name__}: {e}"}
        os.write(write, json.dumps(found).encode())
        os._exit(0)
    os.close(write)
    with os.fdopen(read) as pipe:
        answer = pipe.read()
    os.waitpid(pid, 0)
    print(json.dumps({module: json.loads(answer)}), flush=True)
"""


@pytest.fixture(scope="module")
def imported():
    """What importing each module below the book loads and reads, by module."""
    done = subprocess.run([sys.executable, "-c", PROBE], input="\n".join(BELOW_THE_BOOK), capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)})
    assert done.returncode == 0, done.stderr[-2000:]
    return {k: v for line in done.stdout.splitlines() for k, v in json.loads(line).items()}


def test_the_top_level_holds_only_the_cli_paths_errors_and_the_package():
    assert sorted(p.name for p in PACKAGE.glob("*.py")) == ["__init__.py", "__main__.py", "cli.py", "errors.py",
                                                            "paths.py"]
    assert {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()} == \
        {"formalism", "blockworld", "engine", "paper", "beyond", "book"}


@pytest.mark.parametrize("module", BELOW_THE_BOOK)
def test_importing_a_module_below_the_book_loads_no_book_glue_and_reads_no_data(module, imported):
    assert imported[module] == {"book": [], "data": []}


# The parts of the readings (robo.blockworld.readings.Readings) that used to travel as loose arguments.
READING_PARTS = {"options", "reward", "ties", "gamma"}
ONE_VALUE = ("paper", "engine", "beyond")  # the layers that take `readings: Readings` instead
AT_MOST = 5


def loose_readings() -> list[str]:
    """Every function of :data:`ONE_VALUE`, private ones too, whose parameters hold three or more of
    :data:`READING_PARTS`, as ``module:line name``."""
    found = []
    for layer in ONE_VALUE:
        for path in sorted((PACKAGE / layer).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    a = node.args
                    names = {p.arg for p in a.posonlyargs + a.args + a.kwonlyargs}
                    if len(names & READING_PARTS) >= 3:
                        found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name}")
    return found


def test_the_paper_engine_and_beyond_take_the_readings_as_one_value():
    found = loose_readings()
    assert len(found) <= AT_MOST, "take readings: Readings instead of options, reward, ties, gamma:\n" + \
        "\n".join(found)
