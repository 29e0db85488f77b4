"""Extension rules: the paper's uniform one and similar actions for similar unknown states."""
import numpy as np
import pytest
from conftest import worlds
from hypothesis import given, settings
from hypothesis import strategies as st

from robo.blockworld.extension import (
    SIMILAR,
    UNIFORM,
    Extension,
    extend,
    extend_by_similarity,
    extend_family,
    reading_distances,
    similarity_weights,
)
from robo.blockworld.families import parse_family
from robo.blockworld.realization import observe, realize
from robo.blockworld.simulator import World, decode, state_action_space
from robo.blockworld.symmetry import MIRROR_ACTIONS, mirror_states, transform
from robo.engine import batch
from robo.formalism.generalization import cross_utilities
from robo.formalism.policies import extend as uniform_extend
from robo.formalism.policies import random_optimal_policy

SPACE = state_action_space()


def brute_force_row(state, known, pi, distance, k):
    """The similarity rule by its definition, one state at a time, in plain Python."""
    x = decode(state)
    if state in set(known.tolist()):
        return pi[list(known).index(state)]
    ds = []
    for t in known:
        diff = [abs(int(a) - int(b)) for a, b in zip(x, decode(t))]
        ds.append({"l1": sum(diff), "linf": max(diff), "l2": sum(d * d for d in diff) ** 0.5}[distance])
    kth = sorted(ds)[min(k, len(ds)) - 1]
    near = [i for i, d in enumerate(ds) if d <= kth]
    return np.mean([pi[i] for i in near], axis=0)


@pytest.mark.parametrize("distance, k", [("l1", 1), ("linf", 1), ("l2", 1), ("l1", 3), ("linf", 4)])
def test_similarity_extension_matches_its_definition(distance, k):
    m = realize(World(((1, 2), (5, 5), (6, 1))))
    pi = random_optimal_policy(m)
    ext = extend_by_similarity(pi, m.environment, distance, k)
    assert ext.shape == (SPACE.n_states, SPACE.n_actions)
    assert np.all(ext >= 0) and np.allclose(ext.sum(1), 1.0)
    assert np.array_equal(ext[m.states], pi)  # known states keep their rows
    rng = np.random.default_rng(3)
    unknown = np.setdiff1d(np.arange(SPACE.n_states), m.states)
    for s in rng.choice(unknown, 12, replace=False).tolist() + [int(m.states[0])]:
        assert np.allclose(ext[s], brute_force_row(s, m.states, pi, distance, k), atol=1e-12)


def test_nearest_states_are_ties_of_the_minimal_distance():
    known = np.array([0, 7, 42])  # readings (0,0,0,0), (0,0,1,1), (0,1,1,0)
    W = similarity_weights(known, SPACE.n_states)
    D = reading_distances("l1")
    s = 1  # reading (0,0,0,1): distance 1 from state 0 and from state 7, 3 from 42
    assert D[s, 0] == D[s, 7] == 1 and D[s, 42] == 3
    assert np.allclose(W[s], [0.5, 0.5, 0.0])
    assert np.allclose(W[known], np.eye(3))


@settings(max_examples=15)
@given(worlds, st.sampled_from(["l1", "linf", "l2"]))
def test_mirroring_a_world_mirrors_its_similarity_extension(world, distance):
    a, b = realize(world), realize(transform(world, 4))
    ext_a = extend_by_similarity(random_optimal_policy(a), a.environment, distance)
    ext_b = extend_by_similarity(random_optimal_policy(b), b.environment, distance)
    image = mirror_states(np.arange(SPACE.n_states))
    assert np.allclose(ext_b[image][:, MIRROR_ACTIONS], ext_a, atol=1e-12)


@settings(max_examples=10)
@given(worlds)
def test_uniform_rule_is_the_papers_extension(world):
    m = realize(world)
    pi = random_optimal_policy(m)
    assert np.array_equal(extend(pi, m.environment, UNIFORM), uniform_extend(pi, m.environment))


def test_family_extension_matches_one_world_at_a_time():
    family = parse_family("random:2:6:1").worlds
    R = observe(family)
    pol = batch.random_optimal_policies(batch.union(R))
    for rule in (UNIFORM, SIMILAR, Extension("similar", "linf", 2)):
        out = extend_family(pol, R, rule)
        for w, m in enumerate(R):
            pi = pol[R.offsets[w]:R.offsets[w + 1]]
            assert np.allclose(out[w], extend(pi, m.environment, rule), atol=1e-12)


def test_bad_rules_are_refused():
    with pytest.raises(ValueError, match="rule must be one of"):
        Extension("nearest")
    with pytest.raises(ValueError, match="distance must be one of"):
        Extension("similar", "cosine")
    with pytest.raises(ValueError, match="k must be an integer"):
        Extension("similar", k=0)
    R = observe([World()])
    with pytest.raises(ValueError, match="union policy has shape"):
        extend_family(np.ones((3, 3)) / 3, R, SIMILAR)


def test_similarity_generalization_batched_matches_plain_and_symmetry():
    family = parse_family("one-block")
    closed, _ = batch.generalization_utilities(family.worlds, closed_under_symmetry=True, extension=SIMILAR)
    every, _ = batch.generalization_utilities(family.worlds, closed_under_symmetry=False, extension=SIMILAR)
    assert np.abs(closed - every).max() < 1e-9
    ms = list(observe(family.worlds[:5]))
    policies = np.array([extend(random_optimal_policy(m), m.environment, SIMILAR) for m in ms])
    plain = cross_utilities(policies, list(observe(family.worlds))).mean(1)
    assert np.abs(plain - closed[:5]).max() < 1e-9
    uniform, _ = batch.generalization_utilities(family.worlds, closed_under_symmetry=True)
    assert not np.allclose(uniform, closed)  # the rule matters


def test_rules_can_be_named():
    from robo.blockworld.extension import as_extension
    R = observe(parse_family("random:1:3:2").worlds)
    pol = batch.random_optimal_policies(batch.union(R))
    assert np.array_equal(extend_family(pol, R, "similar"), extend_family(pol, R, SIMILAR))
    assert as_extension("uniform") == UNIFORM
    with pytest.raises(ValueError, match="an extension is an Extension"):
        as_extension(3)
    with pytest.raises(ValueError, match="rule must be one of"):
        batch.generalization_utilities(parse_family("random:1:3:2").worlds, extension="nearest")
