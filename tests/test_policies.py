"""Random optimal policies (Sect. 6), extension (Sect. 5) and utility bounds (Sect. 4)."""
import numpy as np
import pytest
from conftest import worlds
from hypothesis import given

from robo.blockworld.realization import realize
from robo.blockworld.simulator import World, state_action_space
from robo.formalism.mdp import evaluate, utility, value_iteration
from robo.formalism.policies import (
    extend,
    optimal_actions,
    optimal_policy,
    optimal_values,
    random_optimal_policy,
    random_policy,
    restrict,
)

GAMMA = 0.95


@given(worlds)
def test_utilities_lie_within_the_reward_bounds(world):
    m = realize(world)
    bound = 1 / (1 - GAMMA)
    for pi in (random_policy(m.n_states), random_optimal_policy(m), optimal_policy(m)):
        v = evaluate(m, pi, GAMMA)
        assert np.all(np.abs(v) <= bound + 1e-9)


@given(worlds)
def test_random_optimal_policy_is_optimal_and_uniform_on_optimal_actions(world):
    m = realize(world)
    mask = optimal_actions(m)
    pi = random_optimal_policy(m)
    assert mask.any(1).all()
    assert np.allclose(pi[mask], np.repeat(1 / mask.sum(1), mask.sum(1)))
    assert np.all(pi[~mask] == 0)
    v_star, _ = optimal_values(m)
    assert np.abs(evaluate(m, pi) - v_star).max() < 1e-8
    assert utility(m, pi) >= utility(m, random_policy(m.n_states))


@given(worlds)
def test_extension_is_uniform_on_unknown_states(world):
    m = realize(world)
    pi = random_optimal_policy(m)
    ext = extend(pi, m.environment)
    space = state_action_space()
    assert ext.shape == (space.n_states, space.n_actions)
    unknown = np.setdiff1d(np.arange(space.n_states), m.states)
    assert np.all(ext[unknown] == 1 / 3)
    assert np.array_equal(restrict(ext, m.environment), pi)


def test_value_iteration_utility_agrees_with_exact_optimum():
    m = realize(World(((2, 3), (5, 5))))
    v_star, _ = optimal_values(m)
    assert abs(value_iteration(m).utility - v_star.mean()) < 1e-4


def test_tie_rules_pick_first_or_last_optimal_action():
    m = realize(World())
    mask = optimal_actions(m)
    ties = np.flatnonzero(mask.sum(1) > 1)
    assert ties.size > 0
    first, last = optimal_policy(m, tie_rule="first"), optimal_policy(m, tie_rule="last")
    s = ties[0]
    assert first[s].argmax() == np.flatnonzero(mask[s])[0]
    assert last[s].argmax() == np.flatnonzero(mask[s])[-1]


def test_every_tie_rule_takes_its_most_preferred_optimal_action():
    from robo.formalism.policies import PREFERENCES
    m = realize(World())
    mask = optimal_actions(m)
    for rule, order in PREFERENCES.items():
        pi = optimal_policy(m, tie_rule=rule)
        assert np.all(pi.sum(1) == 1) and np.all(mask[np.arange(m.n_states), pi.argmax(1)])
        for s in range(m.n_states):  # no optimal action is preferred to the one taken
            taken = order.index(int(pi[s].argmax()))
            assert not any(mask[s, a] for a in order[:taken])


def test_value_iteration_ties_are_an_option():
    m = realize(World(((1, 3),)))
    assert optimal_actions(m, ties="value-iteration").shape == (m.n_states, 3)
    with pytest.raises(ValueError, match="ties must be one of"):
        optimal_actions(m, ties="rounded")
    with pytest.raises(ValueError, match="tie_rule"):
        optimal_policy(m, tie_rule="middle")
