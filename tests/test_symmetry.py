"""The symmetry of the square: rotations keep a realization, mirrors mirror it."""
import numpy as np
import pytest
from conftest import worlds
from hypothesis import given
from hypothesis import strategies as st

from robo.blockworld.families import all_worlds
from robo.blockworld.realization import realize
from robo.blockworld.simulator import World
from robo.blockworld.symmetry import MIRROR_ACTIONS, classes, is_mirror, mirror_states, transform

rotations = st.sampled_from([1, 2, 3])
mirrors = st.sampled_from([4, 5, 6, 7])


@given(worlds, rotations)
def test_rotating_a_world_leaves_its_realization_identical(world, g):
    a, b = realize(world), realize(transform(world, g))
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.P, b.P)
    assert np.array_equal(a.R, b.R)


@given(worlds, mirrors)
def test_mirroring_a_world_mirrors_its_realization(world, g):
    assert is_mirror(g)
    a, b = realize(world), realize(transform(world, g))
    image = mirror_states(a.states)
    assert np.array_equal(np.sort(image), b.states)
    rows = b.environment.index(image)  # row in b of each state of a
    for act in range(3):
        for table_a, table_b in ((a.P, b.P), (a.R, b.R)):  # the reward is mirrored too
            mirrored = np.full_like(table_b[0], np.nan)
            mirrored[np.ix_(rows, rows)] = table_a[act]
            assert np.array_equal(mirrored, table_b[MIRROR_ACTIONS[act]])


def test_group_has_eight_distinct_elements():
    w = World(((0, 1), (2, 5)))
    assert len({transform(w, g) for g in range(8)}) == 8
    assert transform(transform(w, 1), 3) == w


def burnside(ws, elements):
    """Orbit count by Burnside's lemma: the mean number of worlds each element fixes."""
    return sum(sum(transform(w, g) == w for w in ws) for g in elements) / len(elements)


def test_class_counts_follow_burnside():
    for n in (1, 2):
        ws = all_worlds(n)
        for elements in (range(8), range(4), (0, 2), (0, 4)):
            assert classes(ws, elements).max() + 1 == burnside(ws, elements)


@pytest.mark.parametrize("g", [8, -1, 9, 1.0, "1", True])
def test_an_element_is_numbered_0_to_7(g):
    with pytest.raises(ValueError, match="numbered 0..7"):
        transform(World(((0, 1),)), g)
    with pytest.raises(ValueError, match="numbered 0..7"):
        is_mirror(g)
