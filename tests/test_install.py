"""What `pip install .` gives works: a fresh venv, no requirements file, and the commands of the README.

The package is copied first (pyproject.toml, README.md, LICENSE and robo/), so that pip's build leaves nothing in
the checkout. This venv's pip fetches the dependencies from its index into the new one; about half a minute, most
of it the installs and the compiled kernel's first compilation.
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from robo.blockworld.families import parse_family
from robo.paper import experiments

REPO = Path(__file__).resolve().parents[1]
# one worker builds the fresh venv, once, for all three tests (pytest-xdist, `--dist loadgroup`)
pytestmark = pytest.mark.xdist_group("install")


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """A venv with robo installed by `pip install <copy of the checkout>` alone, and a folder to run it in."""
    base = tmp_path_factory.mktemp("fresh")
    source = base / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, source / name)
    shutil.copytree(REPO / "robo", source / "robo", ignore=shutil.ignore_patterns("__pycache__"))
    venv = base / "venv"  # without pip of its own: this venv's pip installs into it (--python)
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    done = subprocess.run(pip(venv, "install", "--quiet", "--no-compile", str(source)), capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    work = base / "work"  # outside any checkout: the cache goes to work/.cache
    work.mkdir()
    return venv, work


def pip(venv, *args) -> list[str]:
    return [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), *args]


def robo(fresh, *args):
    venv, work = fresh
    env = {k: v for k, v in os.environ.items() if k not in ("ROBO_CACHE", "ROBO_ROOT", "PYTHONPATH")}
    return subprocess.run([str(venv / "bin" / "robo"), *args], capture_output=True, text=True, cwd=work, env=env)


def test_the_install_holds_what_pyproject_declares_and_no_extra(fresh):
    venv, _ = fresh
    listed = subprocess.run(pip(venv, "list", "--format", "json"), capture_output=True, text=True, check=True)
    installed = {p["name"].lower().replace("_", "-") for p in json.loads(listed.stdout)}
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {d.split(">")[0].split("=")[0].split("[")[0].strip().lower() for d in declared}
    assert "numba" in names and names <= installed
    assert not {"dask", "distributed", "gymnasium", "papermill", "matplotlib"} & installed, "extras stay extras"


def test_world_generalize_and_rank_run_from_a_fresh_install(fresh):
    world = robo(fresh, "world", "0,3", "3,5", "--json")
    assert world.returncode == 0, world.stderr
    assert json.loads(world.stdout)["n_states"] == 126
    generalize = robo(fresh, "generalize", "0,3", "3,5", "--family", "two-block", "--json")
    assert generalize.returncode == 0, generalize.stderr
    rank = robo(fresh, "rank", "--family", "two-block", "--json")
    assert rank.returncode == 0, rank.stderr
    worlds = json.loads(rank.stdout)["worlds"]
    here = experiments.rank(parse_family("two-block"))
    assert [w["blocks"] for w in worlds] == [[list(c) for c in b] for b in here.blocks]
    assert max(abs(w["utility"] - u) for w, u in zip(worlds, here.utility)) < 1e-12
    assert json.loads(generalize.stdout)["utility"] == pytest.approx(worlds[0]["utility"], abs=1e-12)


def test_without_an_extra_its_command_says_in_one_line_what_to_install(fresh):
    for args, extra in ((["rank", "--family", "one-block", "--scheduler", "local"], "distributed"),
                        (["reproduce"], "book"), (["pdf"], "book")):
        p = robo(fresh, *args)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert lines[0].startswith("robo: error: ") and f"pip install 'robo[{extra}]'" in lines[0]
    synchronous = robo(fresh, "rank", "--family", "one-block", "--scheduler", "synchronous", "--no-progress", "--json")
    assert synchronous.returncode == 0, synchronous.stderr  # the chunks in this process need no Dask
