"""The compiled cross-evaluation kernel (method="compiled") gives the numbers of the other exact methods."""
import numpy as np
import pytest

from robo.engine import batch, kernel
from robo.blockworld.extension import SIMILAR
from robo.blockworld.families import parse_family
from robo.blockworld.realization import observe

EXACT = 1e-12


def trained(worlds, extension="uniform"):
    R = observe(worlds)
    return batch.train(R, extension=extension), R


@pytest.fixture(scope="module")
def one_block():
    return trained(parse_family("one-block").worlds)


@pytest.fixture(scope="module")
def two_block_sample():
    worlds = parse_family("two-block").worlds
    picked = np.random.default_rng(31).choice(len(worlds), 40, replace=False)
    return trained([worlds[i] for i in picked])


@pytest.fixture(scope="module")
def three_block():
    return trained(parse_family("random:3:24:7").worlds)


def agree(policies, R, **kw):
    fast = batch.cross_utilities(policies, R, method="compiled", **kw)
    low = batch.cross_utilities(policies, R, method="low-rank", **kw)
    dense = batch.cross_utilities(policies, R, method="dense", **kw)
    assert fast.shape == low.shape == (policies.shape[0], len(R) if "worlds" not in kw else len(kw["worlds"]))
    assert np.abs(fast - low).max() < EXACT
    assert np.abs(fast - dense).max() < EXACT
    return fast


def test_one_block_family(one_block):
    agree(*one_block)


def test_two_block_sample(two_block_sample):
    agree(*two_block_sample)


def test_random_three_block_worlds(three_block):
    policies, R = three_block
    # also policies far from every reference: uniform everywhere, and random deterministic rows
    rng = np.random.default_rng(5)
    extra = np.concatenate([np.full((1,) + policies.shape[1:], 1 / 3),
                            np.eye(3)[rng.integers(0, 3, (2, policies.shape[1]))]])
    agree(np.concatenate([policies, extra]), R)


def test_similarity_extension_many_distinct_rows():
    policies, R = trained(parse_family("random:2:16:3").worlds, SIMILAR)
    rows, _ = batch.distinct_rows(policies)
    assert len(rows) > 64  # the counting path of the reference rows is not the only one exercised
    rng = np.random.default_rng(11)
    noisy = rng.dirichlet(np.ones(3), policies.shape[:2])
    mix = np.where(rng.random(policies.shape[:2])[..., None] < 0.3, noisy, policies)
    agree(np.concatenate([policies, mix]), R)


def test_chunking_and_threads_give_identical_bits(two_block_sample):
    policies, R = two_block_sample
    a = batch.cross_utilities(policies, R, method="compiled", chunk_worlds=1, workers=1)
    b = batch.cross_utilities(policies, R, method="compiled", chunk_worlds=7, workers=2)
    c = batch.cross_utilities(policies, R, method="compiled", chunk_worlds=64, workers=2)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    # a column on its own, through cross_chunk as the distributed path calls it
    rows, ids = batch.distinct_rows(policies)
    for j in (0, 13, len(R) - 1):
        alone = kernel.cross_chunk(rows, ids, R.subset([j]), np.arange(1), batch.GAMMA)
        assert np.array_equal(alone[:, 0], a[:, j])


def test_duplicate_policies_are_solved_once_with_the_same_bits(two_block_sample):
    policies, R = two_block_sample
    doubled = np.concatenate([policies, policies[::-1]])
    rows, ids = batch.distinct_rows(doubled)
    stats = np.zeros(len(kernel.STATS))
    U = kernel.cross_chunk(rows, ids, R, np.arange(len(R)), batch.GAMMA, stats=stats)
    plain = kernel.cross_chunk(rows, ids, R, np.arange(len(R)), batch.GAMMA, dedupe=False)
    assert np.array_equal(U, plain)
    assert np.array_equal(U[:len(policies)], U[len(policies):][::-1])
    k0 = (U.shape[0] * U.shape[1])  # pairs; at most half of them are solved
    assert stats[0] <= k0 // 2


def test_pairs_with_no_deviation_single_world_single_policy(one_block):
    policies, R = one_block
    # a single policy: it is its own reference everywhere, so every pair has k = 0
    one = policies[:1]
    agree(one, R)
    # the same policy twice, and a single world
    agree(np.concatenate([one, one]), R, worlds=[5])
    u = batch.cross_utilities(policies, R, method="compiled", worlds=[3])
    assert u.shape == (len(policies), 1)
    assert np.abs(u - batch.cross_utilities(policies, R, method="low-rank", worlds=[3])).max() < EXACT


def test_other_gamma(two_block_sample):
    policies, R = two_block_sample
    for gamma in (0.5, 0.99):
        fast = batch.cross_utilities(policies[:10], R, gamma, method="compiled")
        dense = batch.cross_utilities(policies[:10], R, gamma, method="dense")
        assert np.abs(fast - dense).max() < EXACT / (1 - gamma)


def test_lu_solve_matches_numpy():
    rng = np.random.default_rng(2)
    for k in (1, 2, 5, 17, 40):
        A = rng.standard_normal((k, k))
        b = rng.standard_normal(k)
        y = b.copy()
        assert kernel.lu_solve(A.ravel().copy(), y, k, np.empty(k))
        assert np.allclose(y, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
    assert not kernel.lu_solve(np.zeros(4), np.ones(2), 2, np.empty(2))


def test_inverse_matches_numpy():
    rng = np.random.default_rng(3)
    A = np.eye(30) - 0.95 * rng.dirichlet(np.ones(30), 30)
    out = np.empty_like(A)
    kernel.inverse(A.copy(), out, np.empty(30), np.empty(30, np.int64))
    assert np.abs(out - np.linalg.inv(A)).max() < 1e-12
