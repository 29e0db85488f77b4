"""The Gymnasium environment robo/Blockworld-v0 and the sampler it shares with Q-learning."""
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import robo
from robo.blockworld.gym_env import ENV_ID, BlockworldEnv
from robo.blockworld.realization import observe, realize
from robo.blockworld.sampling import EPISODE_STEPS, sampler
from robo.blockworld.simulator import SimulatorOptions, World, decode

B2 = World(((2, 5), (5, 2)))  # a world with many readings shared by several poses


def run(env, actions, seed):
    obs, info = env.reset(seed=seed)
    out = [(tuple(obs), info["pose"])]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        out.append((tuple(obs), r, term, trunc, info["pose"]))
    return out


def test_make_works_right_after_import_robo_in_a_fresh_interpreter():
    code = ("import robo, gymnasium; env = gymnasium.make('robo/Blockworld-v0', world=[(3, 4)]); "
            "obs, _ = env.reset(seed=0); print(env.observation_space.contains(obs), env.spec.max_episode_steps)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", str(EPISODE_STEPS)]


def test_import_robo_works_without_gymnasium():
    code = "import sys; sys.modules['gymnasium'] = None; import robo; print(robo.__version__, 'gym_env' in dir(robo))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == [robo.__version__, "False"]


@pytest.mark.parametrize("dynamics", ["realization", "pose"])
@pytest.mark.parametrize("world", [(), [(3, 4)], [(0, 0), (0, 1), (4, 4)]])
def test_check_env_passes(world, dynamics):
    check_env(gymnasium.make(ENV_ID, world=world, dynamics=dynamics).unwrapped)


def test_spaces_are_the_sensor_readings_and_three_actions():
    env = gymnasium.make(ENV_ID, options=SimulatorOptions(sensor_range=3))
    assert isinstance(env.observation_space, gymnasium.spaces.MultiDiscrete)
    assert env.observation_space.nvec.tolist() == [4, 4, 4, 4]
    assert env.action_space == gymnasium.spaces.Discrete(3)
    obs, info = env.reset(seed=1)
    assert np.array_equal(decode(info["state"], 3), obs)


@pytest.mark.parametrize("dynamics", ["realization", "pose"])
def test_same_seed_same_trajectory_and_another_seed_another(dynamics):
    actions = np.random.default_rng(0).integers(0, 3, 300)
    a = run(gymnasium.make(ENV_ID, world=B2.blocks, dynamics=dynamics), actions, seed=7)
    b = run(gymnasium.make(ENV_ID, world=B2.blocks, dynamics=dynamics), actions, seed=7)
    c = run(gymnasium.make(ENV_ID, world=B2.blocks, dynamics=dynamics), actions, seed=8)
    assert a == b
    assert a != c


def test_reset_poses_come_from_np_random_and_cover_the_start_poses():
    env = BlockworldEnv(B2)
    poses = {env.reset(seed=s)[1]["pose"] for s in range(4000)}
    starts = set(np.flatnonzero(observe([B2]).pose_state[0] >= 0))
    assert len(starts) == 208
    assert poses == starts  # uniform over 208 poses: 4000 draws miss one with probability < 1e-6


def test_episodes_are_truncated_after_the_documented_number_of_steps():
    env = gymnasium.make(ENV_ID, world=[(3, 4)])
    env.reset(seed=0)
    flags = [env.step(0)[2:4] for _ in range(EPISODE_STEPS)]
    assert flags[:-1] == [(False, False)] * (EPISODE_STEPS - 1)
    assert flags[-1] == (False, True)
    short = gymnasium.make(ENV_ID, max_episode_steps=5)
    short.reset(seed=0)
    assert [short.step(1)[3] for _ in range(5)] == [False] * 4 + [True]


@pytest.mark.parametrize("kwargs, message", [
    ({"world": "3,4"}, "world must be a World"),
    ({"world": [(8, 0)]}, "outside the interior"),
    ({"world": 5}, "world must be a World"),
    ({"dynamics": "teleport"}, "dynamics must be one of"),
    ({"render_mode": "human"}, "render_mode must be"),
    ({"options": {"lateral": "turn"}}, "options must be a SimulatorOptions"),
    ({"reward": 1}, "reward must be a RewardFunction"),
])
def test_bad_constructor_arguments_are_one_line_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as err:
        BlockworldEnv(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_steps_are_value_errors():
    env = BlockworldEnv()
    with pytest.raises(ValueError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (3, -1, 1.5, "left", True):
        with pytest.raises(ValueError, match="action must be 0"):
            env.step(bad)
    env.step(np.int64(2))  # numpy integers are fine


def test_render_ansi_draws_the_robot():
    env = gymnasium.make(ENV_ID, world=[(3, 4)], render_mode="ansi")
    _, info = env.reset(seed=3)
    cell, heading = divmod(info["pose"], 4)
    rows = env.render().splitlines()
    assert rows[cell // 8 + 1].split()[cell % 8 + 1] == "^>v<"[heading]
    assert rows[4].split()[5] == "#"


def transition_counts(world, dynamics, n_steps, seed):
    """Counts[a, s, s'] of one long run under a fixed state-dependent policy, and the rewards seen."""
    m = realize(world)
    env = BlockworldEnv(world, dynamics=dynamics)
    rng = np.random.default_rng(seed)
    prefer = rng.integers(0, 3, m.space.n_states)  # the policy: a preferred action 70% of the time
    explore, random_action = rng.random(n_steps) < 0.3, rng.integers(0, 3, n_steps)
    counts = np.zeros(m.P.shape)
    reward_ok = True
    _, info = env.reset(seed=seed)
    for t in range(n_steps):
        if t % EPISODE_STEPS == 0:
            _, info = env.reset()
        s = info["state"]
        a = random_action[t] if explore[t] else prefer[s]
        _, r, _, _, info = env.step(a)
        i, j = m.environment.index([s, info["state"]])
        counts[a, i, j] += 1
        reward_ok &= r == m.R[a, i, j]
    return m, counts, reward_ok


def pearson(P, counts):
    """Pearson's X^2 over every (a, s) whose expected counts are all >= 5 (Cochran's rule), and its df."""
    n = counts.sum(-1, keepdims=True)
    expected = n * P
    support = P > 0
    rows = (support.sum(-1) > 1) & np.all(~support | (expected >= 5), axis=-1)
    terms = np.where(support, (counts - expected) ** 2 / np.where(support, expected, 1.0), 0.0)
    return terms[rows].sum(), int((support[rows].sum(-1) - 1).sum())


def test_empirical_transition_frequencies_match_the_realization():
    # Under dynamics="realization" every step redraws the hidden pose, so given (s, a) the successors are
    # independent draws from P(.|a, s) whatever the policy: the counts of each (a, s) are multinomial and
    # Pearson's statistic is chi-square with df degrees of freedom. A correct sampler passes p > 1e-3 for
    # all but one seed in a thousand; the seed is fixed, so the test is deterministic.
    m, counts, reward_ok = transition_counts(B2, "realization", 20_000, seed=0)
    assert counts[m.P == 0].sum() == 0  # nothing outside P's support, exactly
    assert reward_ok  # every reward is R(s', a, s)
    x2, df = pearson(m.P, counts)
    assert df >= 40  # most stochastic rows are tested
    assert stats.chi2.sf(x2, df) > 1e-3
    # the test has power: a robot that keeps its true pose does not see P's frequencies under this policy
    m, counts, reward_ok = transition_counts(B2, "pose", 20_000, seed=0)
    assert counts[m.P == 0].sum() == 0 and reward_ok  # but stays in P's support
    x2, df = pearson(m.P, counts)
    assert stats.chi2.sf(x2, df) < 1e-6


def test_single_robot_step_agrees_with_the_vectorized_sampler():
    R = observe([World(), B2, World(((0, 0),))], SimulatorOptions(estimate="stationary"))
    rng = np.random.default_rng(1)
    for dynamics in ("realization", "pose"):
        S = sampler(R, dynamics)
        w = rng.integers(0, 3, 500)
        pose = S.reset(w, rng.random(500))
        a, u = rng.integers(0, 3, 500), rng.random(500)
        new, r = S.step(w, pose, a, u)
        one = [S.step_one(int(w[i]), int(pose[i]), int(a[i]), float(u[i])) for i in range(500)]
        assert [p for p, _ in one] == new.tolist()
        assert [x for _, x in one] == r.tolist()
        assert np.all(S.state[w, new] >= 0)  # every pose moved into shows a state of S_E


def test_redrawn_poses_follow_the_estimate_weights_exactly():
    R = observe([B2], SimulatorOptions(estimate="stationary"))
    S = sampler(R)
    shown = R.pose_state[0]
    g = np.bincount(shown[shown >= 0]).argmax()  # the state shown by the most poses, unequally weighted
    poses = np.flatnonzero(shown == g)
    share = R.weight[0, poses] / R.weight[0, poses].sum()
    assert poses.size == 8 and np.ptp(share) > 0.002
    # a grid of uniforms falls on each pose in proportion to its weight
    u = (np.arange(100_000) + 0.5) / 100_000
    drawn = S.draw(np.full(u.size, g), u) % 256
    assert np.allclose([np.mean(drawn == p) for p in poses], share, atol=2e-5)
