"""The search for the lost worlds of Figs. 2 and 3, and its command line."""
import json
import os
import subprocess
import sys

import pytest

from robo import World
from robo.blockworld.symmetry import transform
from robo.paper.recover import Objective, anneal, canonical, canonical_layouts, exhaustive, n_classes


def test_symmetry_classes_are_counted_and_named_consistently():
    assert [n_classes(k) for k in range(4)] == [1, 10, 278, 5278]
    assert [sum(len(c) for c in canonical_layouts(k)) for k in range(4)] == [1, 10, 278, 5278]
    world = World(((1, 2), (6, 3), (0, 7)))
    cells = [r * 8 + c for r, c in world.blocks]
    for g in range(8):
        image = transform(world, g)
        assert canonical(r * 8 + c for r, c in image.blocks) == canonical(cells)


def test_exhaustive_search_finds_one_block_b2_as_the_only_match_up_to_one_block():
    found, counts = exhaustive([Objective("B2")], max_blocks=1, progress=False)
    assert counts["B2"] == {0: 0, 1: 1}
    (key,) = found["B2"].matches
    assert key == canonical([2 * 8 + 2])
    values = found["B2"].matches[key]
    assert round(values["B2_optimal"], 3) == 18.877 and round(values["B2_random"], 3) == -4.873


def test_annealing_is_reproducible_for_a_seed():
    runs = [anneal(Objective("B3"), seed=5, budget_evaluations=48, n_chains=8, max_blocks=3, progress=False)
            for _ in range(2)]
    assert runs[0].evaluations == runs[1].evaluations == 48
    assert runs[0].ranked() == runs[1].ranked() and runs[0].matches == runs[1].matches
    other = anneal(Objective("B3"), seed=6, budget_evaluations=48, n_chains=8, max_blocks=3, progress=False)
    assert other.ranked() != runs[0].ranked()


def test_annealing_needs_a_budget():
    with pytest.raises(ValueError, match="budget"):
        anneal(Objective("B2"))


ROBO = [sys.executable, "-m", "robo.cli"]


def run(*args):
    return subprocess.run(ROBO + list(args), capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_recover_writes_the_record_it_prints(tmp_path):
    out = tmp_path / "r.json"
    p = run("recover", "--figure", "fig2", "--max-blocks", "1", "--anneal-blocks", "1", "--json", "--no-progress",
            "--output", str(out))
    assert p.returncode == 0, p.stderr
    printed, written = json.loads(p.stdout), json.loads(out.read_text())
    assert printed == written
    assert set(written["worlds"]) == {"fig2"}
    assert written["worlds"]["fig2"]["search"]["exhaustive"]["evaluations"] == 11


@pytest.mark.parametrize("args, message", [
    (["--figure", "fig4"], "invalid choice"),
    (["--seed", "-1"], "seed must be an integer >= 0"),
    (["--seed", "x"], "seed must be an integer"),
    (["--budget-seconds", "0"], "time budget must be a positive number"),
    (["--budget-evaluations", "-5"], "evaluation budget must be an integer >= 0"),
    (["--budget-evaluations", "5", "--budget-seconds", "5"], "not allowed with argument"),
    (["--max-blocks", "5", "--anneal-blocks", "4"], "must not exceed"),
    (["--anneal-blocks", "64"], "at most 63"),
    (["--output", "/nonexistent/folder/r.json"], "no folder"),
])
def test_recover_bad_input_gets_one_line_and_status_2(args, message):
    p = run("recover", *args)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("robo: error: ") and message in lines[0]
