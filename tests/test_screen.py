"""The fast screen of block layouts on a world's own numbers (robo.paper.screen), its resumable scans, and the
interval test of robo.paper.structure that prunes them."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from robo.blockworld.realization import observe, realize
from robo.blockworld.simulator import World
from robo.blockworld.symmetry import transform
from robo.engine import batch
from robo.engine.distributed import Engine
from robo.formalism.mdp import value_iteration
from robo.formalism.policies import TIE_RULES
from robo.paper import recovered, screen, structure
from robo.paper.recover import (
    MIRROR,
    TARGET,
    canonical,
    canonical_layouts,
    n_classes,
    own_targets,
    random_utilities,
    worlds_of,
)

B1_FIVE = ((0, 3), (1, 6), (2, 1), (5, 2), (5, 5))  # the five-block class the scan found for B1's own numbers
QUIET = Engine("synchronous", progress=False)


def cells(world):
    return [r * 8 + c for r, c in world.blocks]


def every_class(k):
    return screen.layouts_of_prefixes(k, 0, len(screen.prefixes(k)))


@pytest.mark.parametrize("k", [0, 1, 4, 9])
def test_observe_cells_is_observe(k):
    rng = np.random.default_rng(k)
    layouts = np.array([np.sort(rng.choice(64, k, replace=False)) for _ in range(40)]).reshape(40, k)
    R = observe(worlds_of(layouts))
    o = screen.observe_cells(layouts)
    used = R.pose_state >= 0
    assert np.array_equal(o.offsets, R.offsets) and np.array_equal(o.states, R.states)
    assert np.array_equal(o.pose_state, R.pose_state)
    assert np.array_equal(o.successor_state[used], R.successor_state[used])
    assert np.array_equal(o.reward[used], R.reward[used])


def test_canonical_layouts_are_those_of_recover():
    for k in range(4):
        mine = every_class(k)
        assert len(mine) == n_classes(k)
        assert np.array_equal(mine, np.concatenate(list(canonical_layouts(k))))
    world = World(((1, 2), (6, 3), (0, 7), (4, 4)))
    for g in range(8):
        c = cells(transform(world, g))
        assert screen.is_canonical(np.array([sorted(c)]))[0] == (tuple(sorted(c)) == canonical(c))


def test_chunks_cover_every_class_once():
    plan = screen.chunk_plan(4, layouts_per_chunk=50_000)
    assert plan[0][0] == 0 and plan[-1][1] == len(screen.prefixes(4))
    assert all(a[1] == b[0] for a, b in zip(plan, plan[1:]))
    assert sum(len(screen.layouts_of_prefixes(4, lo, hi)) for lo, hi in plan) == n_classes(4)


def test_random_bounds_hold_and_decide():
    rng = np.random.default_rng(1)
    layouts = np.array([np.sort(rng.choice(64, 5, replace=False)) for _ in range(60)])
    o = screen.observe_cells(layouts)
    P, r = screen.random_policy_system(o)
    exact = random_utilities(batch.union(observe(worlds_of(layouts))), exact=True)
    b = screen.random_bounds(P, r, o.offsets)
    assert np.all(np.abs(b["mean"] - exact) <= b["err"] + 1e-12) and b["err"].max() < 1e-7
    target = float(exact[7])  # a target one member hits: it is kept, and each dropped one is truly outside
    b = screen.random_bounds(P, r, o.offsets, target=target)
    kept = np.abs(b["mean"] - target) <= screen.BAND + b["err"]
    assert kept[7] and np.all(kept | (np.abs(exact - target) > screen.BAND))


@pytest.mark.parametrize("name", ["B2", "B3"])
def test_the_scan_keeps_the_stored_b2_and_b3_as_the_only_survivors_of_their_band(name, tmp_path):
    stored = recovered.load()[name]
    opt, rnd = own_targets(name)
    found = {}
    for k in range(len(stored.blocks) + 1):  # every class up to the stored world's block count
        s = screen.scan(k, opt.published, rnd.published, engine=QUIET, runs=tmp_path)
        assert s["classes"] == n_classes(k)
        found.update({tuple(int(x) for x in c): (o, r) for c, o, r in zip(s["cells"], s["optimal"], s["random"])})
    assert list(found) == [canonical(cells(stored))]
    assert opt.matches(found[canonical(cells(stored))][0]) and rnd.matches(found[canonical(cells(stored))][1])


def test_the_five_block_b1_candidate_matches_its_own_numbers():
    opt, rnd = own_targets("B1")
    layout = np.array([sorted(cells(World(B1_FIVE)))])
    assert screen.is_canonical(layout)[0]
    s = screen.screen(layout, opt.published, rnd.published)
    assert list(s["index"]) == [0]
    assert opt.matches(s["optimal"][0]) and rnd.matches(s["random"][0])


# A three-block scan, in small chunks, on targets whose band holds a few classes
KILLED = dict(n_blocks=3, optimal=TARGET["B3_optimal"].published, random=TARGET["B3_random"].published, band=0.05,
              layouts_per_chunk=600)
SURVIVORS = ("cells", "optimal", "random", "n_states")


def test_a_killed_scan_resumes_to_the_result_of_an_uninterrupted_one(tmp_path):
    whole = screen.scan(**KILLED, engine=QUIET, runs=tmp_path / "whole")
    assert whole["classes"] == n_classes(3) and len(whole["cells"]) >= 2  # the band holds several classes
    n_chunks = whole["cost"].chunks
    run = tmp_path / "killed"
    code = ("from robo.paper import screen; from robo.engine.distributed import Engine; "
            f"screen.scan(**{KILLED!r}, engine=Engine('synchronous', progress=False, run_dir={str(run)!r}))")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    chunks = run / "chunks"
    deadline = time.monotonic() + 120
    try:
        while not (chunks.exists() and len(list(chunks.glob("*.npz"))) >= 4):
            assert proc.poll() is None and time.monotonic() < deadline, "the scan ended before it could be killed"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # a crash: no chance to clean up
        proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.npz")}
    assert 4 <= len(before) < n_chunks
    resumed = screen.scan(**KILLED, engine=Engine("synchronous", progress=False, run_dir=run))
    assert (resumed["cost"].reused, resumed["cost"].computed) == (len(before), n_chunks - len(before))
    assert {p: (chunks / p).stat().st_mtime_ns for p in before} == before  # finished chunks were kept as they were
    for key in SURVIVORS:
        assert np.array_equal(resumed[key], whole[key])
    assert (resumed["classes"], resumed["stage1"]) == (whole["classes"], whole["stage1"])
    assert not list(run.glob("**/.*.tmp"))
    assert [s["computed"] for s in resumed["sessions"]][-1] == n_chunks - len(before)


def test_a_scan_refuses_a_run_directory_of_other_settings(tmp_path):
    screen.scan(1, 18.0, -6.0, engine=Engine("synchronous", progress=False, run_dir=tmp_path))
    with pytest.raises(ValueError, match="other settings"):
        screen.scan(1, 18.0, -6.1, engine=Engine("synchronous", progress=False, run_dir=tmp_path))


def test_controlled_bounds_span_random_to_optimal():
    m = realize(World(((2, 2),)))
    vmax, vmin = structure.controlled_bounds(m, np.array([np.ones(m.n_states, bool), np.zeros(m.n_states, bool)]))
    assert round(vmax[0], 3) == TARGET["B2_optimal"].published
    assert round(vmax[1], 3) == round(vmin[1], 3) == TARGET["B2_random"].published
    assert vmin[0] < vmin[1] == vmax[1] < vmax[0]


@pytest.fixture(scope="module")
def partners():
    stored = recovered.load()
    return {"B2": stored["B2"], "B3": stored["B3"]}


@pytest.fixture(scope="module")
def pruning(partners):
    """Certificates with thresholds just under each partner's own optimum, so that they prune small worlds."""
    limits = {n: value_iteration(realize(w)).utility - 0.3 for n, w in partners.items()}
    return structure.certificates(partners, max_size=2, limits=limits), limits


def shown(world, partner):
    """Which of ``partner``'s states ``world`` shows."""
    return np.isin(realize(partner).states, realize(world).states)


def test_the_pruning_never_discards_a_world_the_exhaustive_scan_keeps(partners, pruning):
    certs, limits = pruning
    groups = [every_class(0), every_class(1), every_class(2), every_class(3)[::8], every_class(4)[::150]]
    admitted = np.concatenate([certs.admit(screen.observe_cells(g)) for g in groups])
    worlds = [w for g in groups for w in worlds_of(g)]
    assert 0 < admitted.sum() < len(worlds)  # the test prunes, and keeps
    # a discarded world must be one whose best actions on the partner's states it shows stay below the partner's
    # threshold, in both chiralities, for B2 or for B3: then no tie rule and no pi^rand* of it reaches the printed
    # numbers, and the exhaustive scan could not keep it. Checked by value iteration, on a spread of them.
    discarded = np.flatnonzero(~admitted)
    sample = [worlds[i] for i in discarded[np.linspace(0, discarded.size - 1, min(30, discarded.size)).astype(int)]]
    fails = np.zeros(len(sample), bool)
    for name, w in partners.items():
        both = np.ones(len(sample), bool)
        for image in (w, transform(w, MIRROR)):
            vmax, _ = structure.controlled_bounds(realize(image), np.array([shown(x, image) for x in sample]),
                                                  accuracy=1e-8)
            both &= vmax < limits[name]
        fails |= both
    assert fails.all()


def test_a_policy_scores_within_the_interval_of_the_states_it_shows(partners):
    rng = np.random.default_rng(3)
    worlds = [World(tuple(divmod(int(c), 8) for c in rng.choice(64, k, replace=False))) for k in (3, 5, 5, 8)]
    R = observe(worlds)
    m = batch.union(R)
    policies = np.concatenate([batch.extend(batch.optimal_policies(m, tie_rule=rule), R) for rule in TIE_RULES]
                              + [batch.extend(batch.random_optimal_policies(m), R)])
    for image in (partners["B2"], transform(partners["B3"], MIRROR)):
        scores = batch.cross_utilities(policies, observe([image]))[:, 0].reshape(-1, len(worlds))
        vmax, vmin = structure.controlled_bounds(realize(image), np.array([shown(x, image) for x in worlds]))
        assert np.all(scores <= vmax + 1e-7) and np.all(scores >= vmin - 1e-7)
