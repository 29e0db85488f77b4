"""The chunked Dask path: the same numbers as the single-process path, bit for bit, and runs that resume."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from conftest import robo_main
from dask.distributed import Client, LocalCluster

from robo.blockworld.families import parse_family
from robo.blockworld.readings import Readings
from robo.blockworld.realization import observe
from robo.engine import batch, distributed
from robo.engine.distributed import Engine
from robo.formalism.generalization import family_utility
from robo.paper import experiments

SAMPLE = parse_family("random:3:40:1")
ONE_BLOCK = parse_family("one-block")


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def reference():
    return batch.generalization_utilities(SAMPLE.worlds)


def quiet(scheduler, **kw):
    return Engine(scheduler, progress=False, **kw)


def test_local_cluster_equals_single_process_bit_for_bit(client, reference, tmp_path):
    res = distributed.generalization_utilities(SAMPLE.worlds, engine=quiet(client, chunk_worlds=7, run_dir=tmp_path))
    assert np.array_equal(res.utility, reference[0])
    assert np.array_equal(res.n_states, reference[1])
    assert res.cost.computed == res.cost.chunks == -(-len(batch.plan(SAMPLE.worlds).evaluated) // 7)
    assert res.cost.workers == 2


@pytest.mark.parametrize("chunk_worlds", [1, 3, 64])
def test_any_chunking_in_process_gives_the_same_bits(reference, tmp_path, chunk_worlds):
    res = distributed.generalization_utilities(SAMPLE.worlds,
                                               engine=quiet("synchronous", chunk_worlds=chunk_worlds, run_dir=tmp_path))
    assert np.array_equal(res.utility, reference[0])


def test_family_closed_under_symmetry_agrees_on_every_scheduler(client, tmp_path):
    u, n_states = batch.generalization_utilities(ONE_BLOCK.worlds, closed_under_symmetry=True)
    for engine in (quiet("synchronous", chunk_worlds=1, run_dir=tmp_path / "a"),
                   quiet(client, chunk_worlds=5, run_dir=tmp_path / "b")):
        res = distributed.generalization_utilities(ONE_BLOCK.worlds, closed_under_symmetry=True, engine=engine)
        assert np.array_equal(res.utility, u) and np.array_equal(res.n_states, n_states)
    # Sect. 9.2's printed extremes, through the chunked path
    assert round(res.utility.max(), 3) == 14.873 and round(res.utility.min(), 3) == 13.584


def test_rank_on_a_scheduler_given_by_its_address(client, tmp_path):
    family = parse_family("random:3:20:4")
    address = client.scheduler.address  # a string such as tcp://127.0.0.1:PORT, as the command line gives it
    assert isinstance(address, str) and address.startswith("tcp://")
    table = experiments.rank(family, engine=quiet(address, chunk_worlds=6, run_dir=tmp_path))
    assert table.attrs["cost"].scheduler == address and table.attrs["cost"].computed == table.attrs["cost"].chunks
    pd.testing.assert_frame_equal(table, experiments.rank(family), check_exact=True)


def test_sharing_nothing_in_chunks_equals_the_single_process_path_bit_for_bit(tmp_path):
    u, n_states = batch.generalization_utilities(ONE_BLOCK.worlds, closed_under_symmetry=True, use_symmetry=False)
    res = distributed.generalization_utilities(ONE_BLOCK.worlds, closed_under_symmetry=True, use_symmetry=False,
                                               engine=quiet("synchronous", chunk_worlds=16, run_dir=tmp_path))
    assert np.array_equal(res.utility, u) and np.array_equal(res.n_states, n_states)
    assert res.cost.chunks == 4 and res.cost.pairs == 64 * 64  # every world on its own
    shared = distributed.generalization_utilities(ONE_BLOCK.worlds, closed_under_symmetry=True,
                                                  engine=quiet("synchronous", run_dir=tmp_path / "shared"))
    assert np.abs(shared.utility - res.utility).max() < 1e-9


@pytest.mark.parametrize("where", ["a-file", "a-file/below"])
def test_a_run_dir_that_cannot_be_made_is_refused_before_anything_runs(tmp_path, where):
    (tmp_path / "a-file").write_text("")
    with pytest.raises(ValueError, match="cannot use run dir .*: .*not a directory"):
        distributed.generalization_utilities(SAMPLE.worlds[:2], engine=quiet("synchronous", run_dir=tmp_path / where))
    assert [p.name for p in tmp_path.iterdir()] == ["a-file"]


def test_extra_policies_over_a_family(client, tmp_path):
    sources = observe(parse_family("random:2:2:9").worlds)
    policies = batch.train(sources)
    res = distributed.family_utilities(policies, SAMPLE.worlds, engine=quiet(client, chunk_worlds=9, run_dir=tmp_path))
    assert np.array_equal(res.utility, batch.family_utilities(policies, SAMPLE.worlds))
    family = observe(SAMPLE.worlds)
    plain = [family_utility(pi, list(family)) for pi in policies]  # one exact solve per pair
    assert np.abs(res.utility - plain).max() < 1e-9


def test_resume_recomputes_only_missing_chunks(reference, tmp_path):
    engine = quiet("synchronous", chunk_worlds=4, run_dir=tmp_path)
    first = distributed.generalization_utilities(SAMPLE.worlds, engine=engine)
    chunks = sorted((tmp_path / "chunks").iterdir())
    for lost in chunks[2:4]:
        lost.unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in chunks if p.exists()}
    again = distributed.generalization_utilities(SAMPLE.worlds, engine=engine)
    assert (again.cost.reused, again.cost.computed) == (first.cost.chunks - 2, 2)
    assert {p.name: p.stat().st_mtime_ns for p in chunks if p.name in kept} == kept
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == [p.name for p in chunks]
    assert np.array_equal(again.utility, reference[0])


def test_other_settings_never_reuse_chunks(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBO_CACHE", str(tmp_path))
    worlds = SAMPLE.worlds[:6]
    runs = [distributed.generalization_utilities(worlds, Readings(gamma=g), engine=quiet("synchronous"))
            for g in (0.95, 0.9)]
    monkeypatch.setattr(distributed, "code_hash", lambda *module, **data: "changed code")
    runs.append(distributed.generalization_utilities(worlds, engine=quiet("synchronous")))
    assert len({r.cost.run_dir for r in runs}) == 3
    assert all(r.cost.computed == r.cost.chunks and r.cost.reused == 0 for r in runs)
    assert all(r.cost.run_dir.parent == tmp_path / "runs" for r in runs)
    assert not np.array_equal(runs[0].utility, runs[1].utility)
    assert np.array_equal(runs[0].utility, runs[2].utility)


def test_a_truncated_or_corrupt_chunk_is_reported_in_one_line_and_computed_again(reference, tmp_path, caplog):
    engine = quiet("synchronous", chunk_worlds=5, run_dir=tmp_path)
    first = distributed.generalization_utilities(SAMPLE.worlds, engine=engine)
    chunks = sorted((tmp_path / "chunks").iterdir())
    chunks[1].write_bytes(chunks[1].read_bytes()[:100])  # truncated
    chunks[2].write_bytes(b"not a zip file at all")  # corrupt
    with caplog.at_level("WARNING", logger="robo"):
        again = distributed.generalization_utilities(SAMPLE.worlds, engine=engine)
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 2 and all("unreadable" in m and "computing it again" in m and "\n" not in m for m in warned)
    assert (again.cost.reused, again.cost.computed) == (first.cost.chunks - 2, 2)
    assert np.array_equal(again.utility, reference[0]) and np.array_equal(again.utility, first.utility)


def test_a_run_directory_holding_other_settings_is_refused(tmp_path):
    worlds = SAMPLE.worlds[:4]
    distributed.generalization_utilities(worlds, engine=quiet("synchronous", run_dir=tmp_path))
    with pytest.raises(ValueError, match="other settings"):
        distributed.generalization_utilities(worlds, Readings(gamma=0.9), engine=quiet("synchronous", run_dir=tmp_path))


def test_workers_running_other_code_are_refused(client, tmp_path, monkeypatch):
    monkeypatch.setattr(distributed, "code_hash", lambda *module, **data: "not what the workers run")
    with pytest.raises(ValueError, match="other code"):
        distributed.generalization_utilities(SAMPLE.worlds[:4], engine=quiet(client, run_dir=tmp_path))


@pytest.mark.parametrize("kw, message", [
    ({"scheduler": "tcp://nohost"}, "malformed scheduler"),
    ({"scheduler": "http://a:1"}, "malformed scheduler"),
    ({"scheduler": "tcp://a:70000"}, "malformed scheduler"),
    ({"workers": 0}, "workers must be a positive integer"),
    ({"chunk_worlds": 0}, "chunk_worlds must be a positive integer"),
    ({"chunk_worlds": 2.5}, "chunk_worlds must be a positive integer"),
])
def test_engine_rejects_bad_settings(kw, message):
    with pytest.raises(ValueError, match=message):
        Engine(**kw)


ROBO = [sys.executable, "-m", "robo.cli"]
# enough chunks (about 200) that the run is still going when the test has seen 8 of them, even on a busy machine
KILLED = ["rank", "--family", "random:3:400:2", "--json", "--no-progress"]


def test_a_killed_run_resumes_without_losing_or_recomputing_a_chunk(tmp_path):
    run_dir = tmp_path / "run"
    args = ROBO + KILLED + ["--chunk-worlds", "2", "--workers", "2", "--run-dir", str(run_dir)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                            start_new_session=True)  # its own process group: the driver and its cluster
    chunks = run_dir / "chunks"
    deadline = time.monotonic() + 120
    try:
        while not (chunks.exists() and len(list(chunks.glob("*.npz"))) >= 8):
            assert proc.poll() is None and time.monotonic() < deadline, "the run ended before it could be killed"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # a crash: no chance to clean up
        proc.wait()
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in chunks.glob("*.npz")}
    n_chunks = -(-len(batch.plan(parse_family(KILLED[2]).worlds).evaluated) // 2)
    assert 8 <= len(before) < n_chunks

    # resumed here on another scheduler: the run directory does not depend on it
    resumed = subprocess.run(args + ["--scheduler", "synchronous"], capture_output=True, text=True, env=env)
    assert resumed.returncode == 0, resumed.stderr
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in chunks.glob("*.npz")}
    assert sorted(after) == [f"{i:05d}.npz" for i in range(n_chunks)]  # every chunk, each once
    assert {name: after[name] for name in before} == before  # finished chunks were not written again
    assert not list(run_dir.glob("**/.*.tmp"))

    uninterrupted = robo_main(*KILLED, "--scheduler", "synchronous")  # in this process, without a run directory
    assert json.loads(resumed.stdout) == json.loads(uninterrupted.stdout)
