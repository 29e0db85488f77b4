"""Every number the paper prints that the text alone determines, under the default readings."""
import numpy as np
import pytest

from robo.blockworld.families import parse_family
from robo.blockworld.realization import observe
from robo.blockworld.simulator import World
from robo.formalism.generalization import generalization_utilities
from robo.paper.experiments import rank, world_summary


def printed(x):
    return round(float(x), 3)


def test_empty_world_utilities_example_3():
    s = world_summary(World())
    assert printed(s["optimal"]) == 19.264
    assert printed(s["random"]) == -4.473


@pytest.fixture(scope="module")
def one_block():
    return rank(parse_family("one-block"))


def test_one_block_utility_range_sect_9_2(one_block):
    assert printed(one_block.utility.min()) == 13.584
    assert printed(one_block.utility.max()) == 14.873


def test_one_block_has_exactly_eight_best_worlds_with_100_states(one_block):
    best = one_block[one_block.utility.map(printed) == printed(one_block.utility.max())]
    assert len(best) == 8
    assert set(best.n_states) == {100}


def test_state_counts_one_and_two_blocks():
    one = observe(parse_family("one-block").worlds).n_states
    two = observe(parse_family("two-block").worlds).n_states
    assert (one.min(), one.max()) == (65, 104)
    assert (two.min(), two.max()) == (51, 143)


def test_one_block_utility_is_symmetric_without_using_symmetry():
    family = parse_family("one-block")
    u = generalization_utilities(observe(family.worlds))  # every world computed on its own
    grid = np.zeros((8, 8))
    for world, value in zip(family.worlds, u):
        grid[world.blocks[0]] = value
    for image in (np.rot90(grid), grid[:, ::-1], grid.T):
        assert np.allclose(image, grid, atol=1e-9)


def test_the_best_two_block_world_has_126_states_sect_9_3(two_block_ranking):
    two = two_block_ranking
    assert int(two.n_states.iloc[0]) == 126
