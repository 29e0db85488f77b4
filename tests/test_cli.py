"""The command line: its JSON contract and its one-line errors (exit status 2)."""
import json
import os
import subprocess
import sys

import pytest

ROBO = [sys.executable, "-m", "robo.cli"]


def run(*args):
    return subprocess.run(ROBO + list(args), capture_output=True, text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_world_json_for_the_empty_world():
    p = run("world", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) == {"blocks", "gamma", "n_states", "utility"}
    assert out["blocks"] == [] and out["gamma"] == 0.95 and out["n_states"] == 56
    assert round(out["utility"]["optimal"], 3) == 19.264
    assert round(out["utility"]["random"], 3) == -4.473
    assert round(out["utility"]["random_optimal"], 3) == 19.264


def test_world_text_draws_the_world():
    p = run("world", "0,0", "7,7")
    assert p.returncode == 0
    lines = p.stdout.splitlines()
    assert lines[1].split()[1] == "#" and lines[8].split()[8] == "#"
    assert any(line.startswith("|S_E| =") for line in lines)


def test_world_json_blocks_and_gamma():
    out = json.loads(run("world", "3,4", "0,0", "--gamma", "0.9", "--json").stdout)
    assert out["blocks"] == [[0, 0], [3, 4]] and out["gamma"] == 0.9
    assert out["utility"]["optimal"] <= 1 / (1 - 0.9)


def test_generalize_json():
    out = json.loads(run("generalize", "1,3", "--family", "one-block", "--json").stdout)
    assert out == {**out, "blocks": [[1, 3]], "family": "one-block", "n_worlds": 64}
    assert round(out["utility"], 3) == 14.873


def test_rank_one_block_json_reproduces_sect_9_2():
    out = json.loads(run("rank", "--family", "one-block", "--json").stdout)
    assert out["family"] == "one-block" and out["n_worlds"] == 64 and len(out["worlds"]) == 64
    u = [w["utility"] for w in out["worlds"]]
    assert u == sorted(u, reverse=True)
    assert round(u[0], 3) == 14.873 and round(u[-1], 3) == 13.584
    assert out["worlds"][0]["n_states"] == 100
    assert sorted(tuple(w["blocks"][0]) for w in out["worlds"]) == [(r, c) for r in range(8) for c in range(8)]


def test_rank_random_family_is_reproducible():
    a = json.loads(run("rank", "--family", "random:2:5:7", "--json").stdout)
    b = json.loads(run("rank", "--family", "random:2:5:7", "--json").stdout)
    assert a == b and a["n_worlds"] == 5
    assert all(len(w["blocks"]) == 2 for w in a["worlds"])


def test_rank_in_resumable_chunks_prints_the_same_json(tmp_path):
    chunked = run("rank", "--family", "random:3:12:1", "--json", "--scheduler", "synchronous", "--chunk-worlds", "5",
                  "--run-dir", str(tmp_path))
    assert chunked.returncode == 0, chunked.stderr
    assert json.loads(chunked.stdout) == json.loads(run("rank", "--family", "random:3:12:1", "--json").stdout)
    assert "a run of 3 chunks: 0 found on disk, 3 computed" in chunked.stderr
    assert len(list((tmp_path / "chunks").glob("*.npz"))) == 3


@pytest.mark.parametrize("args, message", [
    (["world", "8,0"], "outside the interior"),
    (["world", "0,-1"], "outside the interior"),
    (["world", "-1,0"], "outside the interior"),
    (["world", "--bogus"], "unrecognized arguments"),
    (["world", "2,2", "2,2"], "given twice"),
    (["world", "2;2"], "malformed cell"),
    (["world", "2,2,2"], "malformed cell"),
    (["world", "--gamma", "1"], "gamma must be in [0, 1)"),
    (["world", "--gamma", "-0.5"], "gamma must be in [0, 1)"),
    (["world", "--gamma", "abc"], "gamma must be"),
    (["rank", "--family", "five-block"], "unknown family"),
    (["rank", "--family", "random:2:3"], "malformed family"),
    (["rank", "--family", "random:x:3:1"], "malformed family"),
    (["rank", "--family", "random:64:3:1"], "malformed family"),
    (["rank", "--family", "random:2:0:1"], "malformed family"),
    (["rank"], "required: --family"),
    (["generalize", "1,1"], "required: --family"),
    (["world", "--sensor-range", "0"], "sensor range"),
    (["world", "--lateral", "hop"], "invalid choice"),
    (["fly"], "invalid choice"),
    (["rank", "--family", "one-block", "--scheduler", "bogus"], "malformed scheduler"),
    (["rank", "--family", "one-block", "--scheduler", "tcp://host"], "malformed scheduler"),
    (["rank", "--family", "one-block", "--scheduler", "tcp://host:0"], "malformed scheduler"),
    (["rank", "--family", "one-block", "--workers", "0"], "must be a positive integer"),
    (["rank", "--family", "one-block", "--chunk-worlds", "-2"], "must be a positive integer"),
    (["rank", "--family", "one-block", "--chunk-worlds", "many"], "must be a positive integer"),
])
def test_bad_input_gets_one_line_and_status_2(args, message):
    p = run(*args)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("robo: error: ") and message in lines[0]
    assert "Traceback" not in p.stderr


def test_rank_without_symmetry_gives_the_same_ranking():
    shared = json.loads(run("rank", "--family", "one-block", "--json").stdout)
    alone = json.loads(run("rank", "--family", "one-block", "--no-symmetry", "--json").stdout)
    assert alone["n_worlds"] == len(alone["worlds"]) == 64
    # same utilities world by world, within round-off
    u = {tuple(map(tuple, w["blocks"])): w["utility"] for w in shared["worlds"]}
    assert max(abs(u[tuple(map(tuple, w["blocks"]))] - w["utility"]) for w in alone["worlds"]) < 1e-9
