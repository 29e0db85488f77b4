"""The formalism on small MDPs whose answers are known in closed form."""
import numpy as np
import pytest

from robo.formalism.mdp import (
    MDP,
    Environment,
    StateActionSpace,
    action_values,
    check_choice,
    evaluate,
    sweep_bound,
    utility,
    value_iteration,
)
from robo.formalism.policies import optimal_values, random_policy


def make(P, R):
    P = np.asarray(P, float)
    space = StateActionSpace(P.shape[1], tuple(f"a{i}" for i in range(P.shape[0])))
    return MDP(Environment(space, np.arange(P.shape[1]), P), np.asarray(R, float))


def two_state():
    """Action 0 stays, action 1 switches; staying in state 1 pays 1, all else 0."""
    P = [[[1, 0], [0, 1]], [[0, 1], [1, 0]]]
    R = np.zeros((2, 2, 2))
    R[0, 1, 1] = 1.0
    return make(P, R)


def test_single_state_value_is_geometric_series():
    m = make([[[1.0]]], [[[2.0]]])
    for gamma in (0.0, 0.5, 0.95):
        assert evaluate(m, [[1.0]], gamma)[0] == pytest.approx(2.0 / (1 - gamma))


def test_two_state_optimal_values_closed_form():
    gamma = 0.9
    m = two_state()
    res = value_iteration(m, gamma)
    # V*(1) = 1/(1-γ); V*(0) = γ V*(1): switch, then stay forever.
    assert res.v[1] == pytest.approx(1 / (1 - gamma), abs=1e-5)
    assert res.v[0] == pytest.approx(gamma / (1 - gamma), abs=1e-5)
    assert res.utility == pytest.approx(res.v.mean())


def test_random_policy_closed_form():
    gamma = 0.5
    m = two_state()
    # v = r + γ P v with P = 1/2 everywhere, r = (0, 1/2):
    # mean m satisfies v0 = γ m, v1 = 1/2 + γ m, so m = 1/4 + γ m.
    mean = 0.25 / (1 - gamma)
    v = evaluate(m, random_policy(2, 2), gamma)
    assert v == pytest.approx([gamma * mean, 0.5 + gamma * mean])
    assert utility(m, random_policy(2, 2), gamma) == pytest.approx(mean)


def test_value_iteration_agrees_with_exact_evaluation_of_its_greedy_policy():
    rng = np.random.default_rng(0)
    P = rng.dirichlet(np.ones(6), size=(3, 6))
    R = rng.normal(size=(3, 6, 6))
    m = make(P, R)
    res = value_iteration(m, 0.95, 1e-8)
    greedy = np.eye(3)[res.q.argmax(0)]
    assert np.abs(evaluate(m, greedy, 0.95) - res.v).max() < 1e-6


def test_optimal_values_satisfy_bellman_optimality():
    rng = np.random.default_rng(1)
    m = make(rng.dirichlet(np.ones(5), size=(3, 5)), rng.integers(-1, 2, size=(3, 5, 5)))
    v, q = optimal_values(m, 0.95)
    assert np.abs(q.max(0) - v).max() < 1e-9
    assert np.abs(action_values(m, v, 0.95) - q).max() < 1e-12
    # and value iteration is within its accuracy of V*, up to the factor γ/(1-γ)
    res = value_iteration(m, 0.95)
    assert np.abs(res.v - v).max() < 1e-6 * 0.95 / 0.05


@pytest.mark.parametrize("gamma", [1.0, -0.1, 1.5, "x"])
def test_bad_gamma_is_refused(gamma):
    with pytest.raises(ValueError, match=r"gamma must be"):
        value_iteration(two_state(), gamma)


def test_bad_inputs_are_refused():
    space = StateActionSpace(2, ("a",))
    with pytest.raises(ValueError, match="probability vector"):
        Environment(space, np.arange(2), [[[0.5, 0.4], [0, 1]]])
    with pytest.raises(ValueError, match="shape"):
        Environment(space, np.arange(2), np.ones((2, 2, 2)) / 2)
    with pytest.raises(ValueError, match="sorted"):
        Environment(space, np.array([1, 0]), np.ones((1, 2, 2)) / 2)
    with pytest.raises(ValueError, match="policy"):
        evaluate(two_state(), np.ones((2, 3)) / 3)


@pytest.mark.parametrize("gamma", [0.999, 0.9999])
def test_value_iteration_converges_for_gamma_close_to_one(gamma):
    res = value_iteration(two_state(), gamma)  # far more sweeps than the old fixed cap of 100,000 for 0.9999
    assert np.all(np.isfinite(res.v)) and np.abs(res.v).max() <= 1 / (1 - gamma)
    assert res.v[1] == pytest.approx(1 / (1 - gamma), rel=1e-6)


def test_the_sweep_bound_is_enough_and_grows_with_gamma():
    m = two_state()
    for gamma in (0.0, 0.5, 0.95, 0.999):
        bound = sweep_bound(gamma, 1e-6, 1.0)
        assert value_iteration(m, gamma).iterations <= bound
    assert sweep_bound(0.9999, 1e-6, 1.0) > 100_000 > sweep_bound(0.95, 1e-6, 1.0)
    with pytest.raises(RuntimeError, match="did not reach accuracy"):
        value_iteration(m, 0.95, max_iterations=3)


@pytest.mark.parametrize("make_it, message", [
    (lambda: StateActionSpace(-1, ()), "n_states >= 1"),
    (lambda: StateActionSpace(2.5, ("a",)), "n_states >= 1"),
    (lambda: StateActionSpace(2, ()), "non-empty"),
    (lambda: StateActionSpace(2, ("a", "a")), "distinct"),
    (lambda: make([[[1.0]]], [[[np.nan]]]), "R must be finite"),
    (lambda: make([[[1.0]]], [[[np.inf]]]), "R must be finite"),
])
def test_bad_spaces_and_rewards_are_refused(make_it, message):
    with pytest.raises(ValueError, match=message) as e:
        make_it()
    assert "\n" not in str(e.value)


def test_check_choice_names_the_allowed_values_without_quotes():
    assert check_choice("colour", "red", ("red", "blue")) == "red"
    with pytest.raises(ValueError, match=r"^colour must be one of red, blue, got 'green'$"):
        check_choice("colour", "green", ("red", "blue"))
    with pytest.raises(ValueError, match="colour must be one of"):
        check_choice("colour", ["red"], ("red", "blue"))  # unhashable
