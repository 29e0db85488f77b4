"""Families of worlds: their names, their random draws and whether the symmetry shortcut applies."""
import numpy as np
import pytest

from robo.blockworld.families import Family, parse_family, random_worlds
from robo.blockworld.simulator import World
from robo.blockworld.symmetry import transform
from robo.engine import batch
from robo.paper.experiments import rank


@pytest.mark.parametrize("spec", ["random:1_0:2:0", "random: 2:2:0", "random:2:2:0 ", "random:+2:2:0", "random:2:2:-1",
                                  "random:\u0662:2:0", "random:2:\uff12:0", "random:2:2", "random:2:2:0:1",
                                  "random:64:2:0", "random:2:0:0", "random:2:2:1e3"])
def test_malformed_random_families_are_refused(spec):
    with pytest.raises(ValueError, match="malformed family"):
        parse_family(spec)


def test_a_family_is_named_by_its_canonical_spelling():
    padded, plain = parse_family("random:02:3:007"), parse_family("random:2:3:7")
    assert padded.name == plain.name == "random:2:3:7"
    assert padded.worlds == plain.worlds
    assert parse_family("two-block").name == "two-block"


@pytest.mark.parametrize("rng", [0, None, np.random.RandomState(0), "seed"])
def test_random_worlds_need_a_generator(rng):
    with pytest.raises(ValueError, match="numpy.random.Generator"):
        random_worlds(2, 3, rng)


def test_random_worlds_follow_their_generator():
    a = random_worlds(3, 4, np.random.default_rng(5))
    assert a == random_worlds(3, 4, np.random.default_rng(5)) != random_worlds(3, 4, np.random.default_rng(6))
    assert all(len(w.blocks) == 3 for w in a)


def test_closed_under_symmetry_is_computed_from_the_worlds():
    for name in ("one-block", "two-block"):
        assert parse_family(name).closed_under_symmetry
    one = parse_family("one-block").worlds
    assert not Family("one-block", one[:10]).closed_under_symmetry  # the name does not decide it
    assert not parse_family("random:2:8:0").closed_under_symmetry
    w = World(((0, 1), (2, 5)))
    orbit = tuple(transform(w, g) for g in range(8))
    assert Family("an orbit", orbit).closed_under_symmetry
    assert Family("an orbit twice", orbit + orbit).closed_under_symmetry
    assert not Family("one image twice", orbit + orbit[:1]).closed_under_symmetry  # counts repeated worlds
    assert Family("empty worlds", (World(), World())).closed_under_symmetry


def test_a_subset_named_like_a_complete_family_is_ranked_without_the_shortcut():
    subset = Family("one-block", parse_family("one-block").worlds[:10])  # holds mirror pairs such as 0,1 and 1,0
    table = rank(subset).sort_values("world")
    alone, _ = batch.generalization_utilities(subset.worlds, use_symmetry=False)
    assert np.abs(table.utility.to_numpy() - alone).max() < 1e-9
    shortcut, _ = batch.generalization_utilities(subset.worlds, closed_under_symmetry=True)
    assert np.abs(shortcut - alone).max() > 1e-6  # what the name-based shortcut would have given


def test_all_worlds_are_the_checked_worlds_of_their_cells():
    # all_worlds skips World's checks (World.trusted): each world equals the checked one of its cells
    from robo.blockworld.families import all_worlds
    for n in (0, 1, 2):
        worlds = all_worlds(n)
        assert all(World(w.blocks) == w and hash(World(w.blocks)) == hash(w) for w in worlds)
        assert len(set(worlds)) == len(worlds)
