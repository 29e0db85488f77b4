"""Tables for the chapters: other worlds' policies evaluated over a family."""
import numpy as np

from robo.blockworld import World
from robo.distributed import Engine
from robo.experiments import best_by_blocks, generalize, random_policy_utilities, rank, transfer
from robo.families import parse_family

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
