"""The experiments: worlds' policies evaluated over a family, and the counts of realizations and fingerprints."""
import numpy as np

from robo.blockworld.families import parse_family
from robo.blockworld.simulator import SimulatorOptions, World
from robo.blockworld.symmetry import transform
from robo.engine.distributed import Engine
from robo.paper import experiments
from robo.paper.experiments import best_by_blocks, generalize, random_policy_utilities, rank, transfer

TARGET = parse_family("random:2:6:3")


def test_transfer_matches_generalize_and_the_chunked_path(tmp_path):
    sources = [World(((1, 3),)), World(((0, 0), (4, 5)))]
    table = transfer(sources, TARGET)
    assert sorted(table.world) == [0, 1] and list(table.utility) == sorted(table.utility, reverse=True)
    for row in table.itertuples():
        assert abs(row.utility - generalize(sources[row.world], TARGET)) < 1e-9
    chunked = transfer(sources, TARGET, engine=Engine("synchronous", chunk_worlds=2, run_dir=tmp_path, progress=False))
    assert chunked.equals(table)


def test_best_by_blocks_puts_each_familys_best_over_the_target():
    table = rank(TARGET)
    out = best_by_blocks(TARGET, table, sources=("one-block",))
    assert list(out.source) == ["one-block", TARGET.name] and list(out.n_blocks) == [1, 2]
    best_one = rank(parse_family("one-block")).iloc[0]
    assert out.blocks[0] == best_one.blocks and out.n_states[0] == best_one.n_states
    assert abs(out.utility[0] - generalize(World(best_one.blocks), TARGET)) < 1e-9
    assert out.utility[1] == table.utility[0] and out.blocks[1] == table.blocks[0]


def test_random_policy_utilities_take_a_seed_or_a_generator():
    by_seed = random_policy_utilities(World(), 4, 3)
    rng = np.random.default_rng(3)
    assert np.array_equal(random_policy_utilities(World(), 4, rng), by_seed)
    assert not np.array_equal(random_policy_utilities(World(), 4, rng), by_seed)  # the generator advanced


def test_rotations_give_one_realization_and_mirrors_one_up_to_a_mirror():
    world = World(((1, 2), (5, 5)))
    images = [transform(world, g) for g in range(8)]
    assert len(set(images)) == 8
    for estimate in ("reachable", "stationary"):
        plain, mirrored = experiments.distinct_realizations(images, SimulatorOptions(estimate=estimate))
        assert (plain, mirrored) == (2, 1)
    assert experiments.distinct_realizations([world, World(((0, 0),))]) == (2, 2)


def test_fingerprints_agree_exactly_when_the_numbers_must():
    base = experiments.fingerprint(TARGET)
    assert experiments.fingerprint(TARGET, SimulatorOptions(estimate="all")) == base  # the estimates coincide here
    assert experiments.fingerprint(TARGET, SimulatorOptions(lateral="sidestep")) != base
    assert experiments.fingerprint(TARGET, gamma=0.9) != base
    assert rank(TARGET, SimulatorOptions(estimate="all")).equals(rank(TARGET))
