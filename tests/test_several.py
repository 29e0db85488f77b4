"""Learning in several environments at once: the improvement guarantee, fixed points, the exact gradient,
the ceiling, the experiments, the bootstrap, the multi-world learner and environment, and the chapter."""
import json

import gymnasium
import numpy as np
import pytest
from conftest import FAILED
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from robo.beyond import learning, several
from robo.beyond import several_experiments as sx
from robo.blockworld.families import parse_family
from robo.blockworld.gym_env import ENV_ID, BlockworldEnv
from robo.blockworld.readings import Readings
from robo.blockworld.realization import observe
from robo.blockworld.sampling import sampler, split
from robo.blockworld.simulator import World
from robo.book import plots, prose
from robo.engine import batch
from robo.formalism.generalization import family_utility
from robo.formalism.policies import optimal_values, random_optimal_policy
from robo.paper.analysis import stratified_bootstrap

ONE_BLOCK = parse_family("one-block").worlds
SMALL_SET = [World(((1, 3),)), World(((2, 5), (5, 2))), World(((0, 0), (4, 4))), World(((3, 3), (3, 4), (6, 1)))]
cells = st.tuples(st.integers(0, 7), st.integers(0, 7))
training_worlds = st.lists(st.sets(cells, min_size=1, max_size=4).map(lambda s: World(tuple(sorted(s)))),
                           min_size=1, max_size=5)


@pytest.fixture(scope="module")
def small():
    return several.training_set(SMALL_SET)


def check_monotone(t, start):
    """Run the iteration by hand; V_j(s) never decreases, in any state of any training world, at any step."""
    policy = start
    v = t.values(policy)[0]
    for step in range(1000):
        new, changed = several.improve(t, policy)
        if not changed.any():
            return policy, step
        w = t.values(new)[0]
        assert np.all(w >= v - t.tolerances(v) / (1 - t.gamma)), "a training world's value decreased"
        assert np.any(w > v + t.tolerances(v)), "a step that changes the policy improves some value"
        policy, v = new, w
    raise AssertionError("did not settle")


@settings(max_examples=12)
@given(training_worlds)
def test_no_training_world_value_decreases_at_any_step(worlds):
    t = several.training_set(worlds)
    check_monotone(t, np.full((t.space.n_states, 3), 1 / 3))
    check_monotone(t, several.best_single(t).policy)


@pytest.mark.parametrize("start", ["random", "best single"])
def test_the_iteration_reaches_a_fixed_point_with_no_improving_action(small, start):
    begin = None if start == "random" else several.best_single(small).policy
    run = several.several_environments(small, begin)
    mask, _ = several.improving_actions(small, run.policy)
    assert not mask.any()
    assert np.array_equal(several.improve(small, run.policy)[0], run.policy)
    assert np.all(np.diff(run.utilities, axis=0) >= -1e-9)  # the recorded per-world utilities, step by step
    assert run.steps == run.changed.size >= 1 and run.utility == pytest.approx(small.utility(run.policy), abs=1e-12)
    by_hand, steps = check_monotone(small, np.full((small.space.n_states, 3), 1 / 3) if begin is None else begin)
    assert steps == run.steps and np.array_equal(by_hand, run.policy)


def test_in_one_world_the_iteration_is_policy_iteration_and_reaches_the_optimum():
    t = several.training_set([World(((2, 5), (5, 2)))])
    run = several.several_environments(t)
    m = t.realizations[0]
    v_star, _ = optimal_values(m)
    v = t.values(run.policy)[0]
    assert np.allclose(v, v_star, atol=1e-8)


def test_states_no_training_world_shows_keep_the_start(small):
    run = several.several_environments(small)
    unknown = ~small.known
    assert np.all(run.policy[unknown] == 1 / 3)


def test_the_exact_gradient_matches_central_finite_differences(small):
    rng = np.random.default_rng(0)
    theta = rng.normal(0, 1, (small.space.n_states, 3))
    value, grad = several.gradient(small, theta)
    assert value == pytest.approx(several.objective(small, theta), abs=1e-12)
    h = 1e-5
    for _ in range(3):  # random directions
        d = rng.normal(size=theta.shape) * small.known[:, None]
        fd = (several.objective(small, theta + h * d) - several.objective(small, theta - h * d)) / (2 * h)
        assert fd == pytest.approx(np.sum(grad * d), rel=1e-6, abs=1e-9)
    states = np.flatnonzero(small.known)[:4]  # single coordinates
    for s in states:
        for a in range(3):
            e = np.zeros_like(theta)
            e[s, a] = h
            fd = (several.objective(small, theta + e) - several.objective(small, theta - e)) / (2 * h)
            assert fd == pytest.approx(grad[s, a], rel=1e-5, abs=1e-9)
    assert np.all(grad[~small.known] == 0)


def test_the_objective_is_sect_7s_utility_and_its_solve_is_the_engines(small):
    theta = np.random.default_rng(1).normal(0, 1, (small.space.n_states, 3))
    pi = several.softmax(theta)
    plain = family_utility(pi, list(observe(SMALL_SET)))
    assert several.objective(small, theta) == pytest.approx(plain, abs=1e-10)
    p = several._point(small, theta)
    assert np.allclose(p.v, batch.evaluate(small.union, pi[small.codes], small.gamma), atol=1e-10)


def test_the_natural_direction_ascends(small):
    theta = np.random.default_rng(2).normal(0, 1, (small.space.n_states, 3))
    _, grad = several.gradient(small, theta)
    natural = several._natural(small, several._point(small, theta))
    assert np.sum(grad * natural) > 0


@pytest.mark.parametrize("step", several.STEPS)
def test_gradient_ascent_is_monotone_and_beats_its_start(small, step):
    a = several.gradient_ascent(small, restarts=1, seed=0, step=step)
    for h in a.histories:
        assert np.all(np.diff(h) >= 0)
    assert a.utility == max(a.start_utilities) == pytest.approx(small.utility(a.policy), abs=1e-9)
    assert a.utility > small.utility(np.full((small.space.n_states, 3), 1 / 3))
    assert np.all(a.policy[~small.known] == pytest.approx(1 / 3))


def test_gradient_ascent_is_reproducible_with_a_seed(small):
    a, b = several.gradient_ascent(small, 2, seed=3), several.gradient_ascent(small, 2, seed=3)
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.start_utilities, b.start_utilities)
    c = several.gradient_ascent(small, 2, seed=4)  # other random starts (the ascents may still meet at one optimum)
    assert all(h[0] != k[0] for h, k in zip(a.histories[1:], c.histories[1:]))
    assert a.histories[0][0] == c.histories[0][0], "start 0 is the uniform policy, whatever the seed"


def test_the_ceiling_bounds_every_method_world_by_world():
    train, test = parse_family("random:2:5:0").worlds, parse_family("random:3:8:1").worlds
    t = several.training_set(train)
    methods = [sx.train(t, m, restarts=1).policy for m in sx.METHODS] + [np.full((1296, 3), 1 / 3)]
    for family in (train, test):
        U = several.world_utilities(np.array(methods), family)
        own = several.optimal_utilities(family)
        assert np.all(U <= own + 1e-9)
        assert own.mean() >= U.mean(1).max()


def test_optimal_utilities_are_each_worlds_own_optimum():
    worlds = [World(), World(((1, 3),)), World(((3, 1),))]  # the last two are rotations of each other
    own = several.optimal_utilities(worlds)
    for w, u in zip(worlds, own):
        m = observe([w])[0]
        assert u == pytest.approx(optimal_values(m)[0].mean(), abs=1e-9)


def test_world_utilities_agree_with_the_plain_evaluation():
    policies = np.array([random_optimal_policy(m) for m in observe([World(((1, 3),))])])
    from robo.formalism.policies import extend
    policies = np.array([extend(policies[0], observe([World(((1, 3),))])[0].environment)])
    family = parse_family("random:2:6:2").worlds
    U = several.world_utilities(policies, family)
    assert U.mean() == pytest.approx(family_utility(policies[0], list(observe(family))), abs=1e-10)


def test_best_single_is_sect_8_on_the_training_set():
    t = several.training_set(ONE_BLOCK)
    b = several.best_single(t)
    assert round(b.utility, 3) == 14.873 and b.world.blocks in {((1, 3),), ((3, 1),), ((1, 4),), ((4, 1),),
                                                                    ((3, 6),), ((6, 3),), ((4, 6),), ((6, 4),)}
    pool = several.singles(ONE_BLOCK)
    assert pool.best(np.arange(64)).utility == pytest.approx(b.utility, abs=1e-9)
    members = [3, 17, 40]
    direct = several.best_single(several.training_set([ONE_BLOCK[i] for i in members]))
    assert pool.best(members).utility == pytest.approx(direct.utility, abs=1e-9)


def test_rotated_copies_count_as_training_worlds():
    w = World(((1, 3),))
    rotated = World(((3, 6),))  # a quarter turn of (1, 3)
    t = several.training_set([w, rotated, World(((2, 2),))])
    assert len(t.realizations) == 2 and sorted(t.weight) == [1.0, 2.0]
    pi = np.random.default_rng(0).dirichlet(np.ones(3), 1296)
    assert t.utility(pi) == pytest.approx(family_utility(pi, list(observe([w, rotated, World(((2, 2),))]))),
                                          abs=1e-10)


# --- The experiments ---------------------------------------------------------------------------

def test_one_family_table_and_gap_closed():
    table = sx.one_family("random:1:6:0", ("random:2:5:0",), restarts=0)
    assert list(table.family.unique()) == ["random:1:6:0", "random:2:5:0"]
    for family, rows in table.groupby("family"):
        u = rows.set_index("method").utility
        assert list(u.index) == list(sx.ROWS)
        assert u.drop("ceiling").max() <= u["ceiling"] + 1e-9
        assert u["several"] == max(u["several from the random policy"], u["several from the best single world"])
        shares = sx.gap_closed(table, family)
        gap = u["ceiling"] - u["best single"]
        assert shares["several"] == pytest.approx((u["several"] - u["best single"]) / gap)
    with pytest.raises(ValueError, match="no rows for family"):
        sx.gap_closed(table, "two-block")


def test_the_curve_is_reproducible_nested_and_bounded():
    kw = dict(family="random:2:12:0", sizes=(1, 2, 4), draws=2, seed=5,
              methods=("several", "best-single", "q-learning"), q_settings=learning.QLearningSettings(steps=400))
    a, b = sx.train_test_curve(**kw), sx.train_test_curve(**kw)
    assert a.equals(b)
    assert set(a.method) == {"several", "best-single", "q-learning", "ceiling"}
    assert len(a) == 3 * 2 * 4
    assert np.allclose(a.gap, a.train - a.test)
    ceiling = a[a.method == "ceiling"].set_index(["m", "draw"])
    for _, rows in a[a.method != "ceiling"].groupby("method"):
        rows = rows.set_index(["m", "draw"])
        assert np.all(rows.train <= ceiling.train + 1e-9) and np.all(rows.test <= ceiling.test + 1e-9)
    # train, test and outside are consistent: the whole family is the training worlds and the others
    n = 12
    for row in a.itertuples():
        assert row.test == pytest.approx((row.m * row.train + (n - row.m) * row.outside) / n)
    c = sx.train_test_curve(**{**kw, "seed": 6})
    assert not np.allclose(c.train, a.train)
    iv = sx.curve_intervals(a, resamples=300, seed=1)
    assert iv.equals(sx.curve_intervals(a, resamples=300, seed=1))
    assert np.all(iv.low <= iv["mean"] + 1e-12) and np.all(iv["mean"] <= iv.high + 1e-12)
    assert set(iv.quantity) == set(sx.QUANTITIES)


def test_choosing_the_training_set():
    table = sx.choose_training_set("random:1:8:0", size=3, draws=2, seed=0)
    assert set(table.rule) == set(sx.RULES)
    greedy = table[table.rule == "greedy"].utility.to_numpy()
    random = table[table.rule == "random"].groupby("m").utility.max().to_numpy()
    assert greedy[0] >= random[0] - 1e-9  # the greedy first pick is the best single choice
    fam = parse_family("random:1:8:0").worlds
    n_states = observe(fam).n_states
    most = table[table.rule == "most states"]
    assert len(observe([World(b) for b in most.blocks]).n_states) == 3
    assert observe([World(most.blocks.iloc[0])]).n_states[0] == n_states.max()


def test_train_and_test_of_the_command_line():
    out = sx.train_and_test("random:1:5:0", "best-single", "random:2:4:0")
    assert out["test_utility"] <= out["ceiling"] + 1e-9
    same = sx.train_and_test("random:1:5:0", "several")
    assert same["train_utility"] == same["test_utility"] and same["train_utility"] <= same["ceiling"] + 1e-9


def test_sizes_up_to():
    assert sx.sizes_up_to(256) == (1, 2, 4, 8, 16, 32, 64, 128, 256)
    assert sx.sizes_up_to(5) == (1, 2, 4, 5) and sx.sizes_up_to(1) == (1,)


@pytest.mark.parametrize("call, message", [
    (lambda: several.training_set([]), "non-empty list of World"),
    (lambda: several.training_set("one-block"), "non-empty list of World"),
    (lambda: several.training_set([(1, 3)]), "non-empty list of World"),
    (lambda: several.several_environments(several.training_set(SMALL_SET[:1]), np.ones((3, 3))), "shape"),
    (lambda: several.several_environments(several.training_set(SMALL_SET[:1]), max_steps=0), "max_steps"),
    (lambda: several.gradient_ascent(several.training_set(SMALL_SET[:1]), restarts=-1), "restarts"),
    (lambda: several.gradient_ascent(several.training_set(SMALL_SET[:1]), step="newton"), "step must be one of"),
    (lambda: several.gradient_ascent(several.training_set(SMALL_SET[:1]), seed=-2), "seed"),
    (lambda: several.gradient(several.training_set(SMALL_SET[:1]), np.zeros((4, 3))), "theta must be"),
    (lambda: several.world_utilities(np.ones((1296, 3)) / 3, SMALL_SET), "a stack"),
    (lambda: several.singles(SMALL_SET).best([7]), "members"),
    (lambda: sx.train(several.training_set(SMALL_SET[:1]), "averaging"), "method must be one of"),
    (lambda: sx.train_test_curve("random:2:4:0", sizes=(1, 8)), "training set sizes must be 1..4"),
    (lambda: sx.train_test_curve("random:2:4:0", sizes=(1,), draws=0), "draws"),
    (lambda: sx.train_test_curve("random:2:4:0", sizes=(1,), methods=("dqn",)), "method must be one of"),
    (lambda: sx.choose_training_set("random:1:3:0", size=4), "at most the family's 3 worlds"),
    (lambda: sx.one_family("seven-block"), "unknown family"),
    (lambda: sx.sizes_up_to(0), "largest training set"),
    (lambda: learning.learn_among([[World()]], [0, 1]), "one seed per set"),
    (lambda: learning.learn_among([World()], [0]), "list of lists of World"),
    (lambda: stratified_bootstrap(np.ones((3, 1))), "numpy.random.Generator"),
    (lambda: stratified_bootstrap(np.ones(3), rng=np.random.default_rng(0)), "(runs, tasks)"),
    (lambda: stratified_bootstrap(np.ones((3, 1)), level=1.5, rng=np.random.default_rng(0)), "level"),
    (lambda: stratified_bootstrap(np.ones((3, 1)), resamples=0, rng=np.random.default_rng(0)), "resamples"),
    (lambda: BlockworldEnv(worlds=[]), "at least one world"),
    (lambda: BlockworldEnv(world=[(1, 1)], worlds=[[(2, 2)]]), "given instead of world"),
])
def test_bad_input_is_a_one_line_value_error(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)


# --- The stratified bootstrap ----------------------------------------------------------------------

def test_the_bootstrap_resamples_runs_within_each_task():
    # rows [0, 1] and [1, 0] have the same mean: resampling whole rows gives no spread, resampling each task's runs does
    scores = np.array([[0.0, 1.0], [1.0, 0.0]])
    point, low, high = stratified_bootstrap(scores, resamples=4000, rng=np.random.default_rng(0))
    # each task's mean is 0, 1/2 or 1 (1/4, 1/2, 1/4); the mean of two is 0 with probability 1/16 > 2.5%
    assert point == 0.5 and low == 0.0 and high == 1.0
    assert stratified_bootstrap(np.full((5, 3), 2.0), rng=np.random.default_rng(0)) == (2.0, 2.0, 2.0)


def test_the_bootstrap_is_reproducible_and_takes_a_statistic():
    x = np.random.default_rng(0).normal(size=(10, 2))
    a = stratified_bootstrap(x, rng=np.random.default_rng(7))
    assert a == stratified_bootstrap(x, rng=np.random.default_rng(7))
    med = stratified_bootstrap(x, statistic=np.median, resamples=500, rng=np.random.default_rng(7))
    assert med[0] == np.median(x) and med[1] <= med[2]


def test_the_bootstrap_interval_covers_the_mean_about_as_often_as_it_says():
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(200):
        x = rng.normal(3.0, 1.0, (20, 1))
        _, low, high = stratified_bootstrap(x, resamples=500, rng=rng)
        hits += low <= 3.0 <= high
    assert 0.86 <= hits / 200 <= 0.99


# --- Learning in several worlds, and the environment ------------------------------------------------

def test_split_gives_an_index_and_a_fresh_uniform():
    u = (np.arange(30_000) + 0.5) / 30_000
    k, rest = split(u, np.full(u.size, 3))
    assert np.bincount(k).tolist() == [10_000] * 3
    assert np.all((0 <= rest) & (rest < 1)) and abs(rest[k == 1].mean() - 0.5) < 1e-3
    k1, rest1 = split(u, np.ones(u.size, np.int64))
    assert np.all(k1 == 0) and np.array_equal(rest1, u)


def test_reset_among_one_world_is_reset():
    S = sampler(observe(SMALL_SET))
    u = np.random.default_rng(0).random(100)
    w = np.arange(100) % 4
    world, pose = S.reset_among(w[:, None], np.ones(100, np.int64), u)
    assert np.array_equal(world, w) and np.array_equal(pose, S.reset(w, u))


def test_a_learner_in_one_world_is_q_learning_and_a_learner_in_several_visits_them_all():
    s = learning.QLearningSettings(steps=2000, checkpoints=1)
    alone = learning.learn_among([[SMALL_SET[1]]], [4], s)[0]
    assert np.array_equal(alone, learning.q_learning(SMALL_SET[1], 4, s).policy)
    both = learning.learn_among([[World(), SMALL_SET[3]], [World(), SMALL_SET[3]]], [1, 1], s)
    assert np.array_equal(both[0], both[1])
    only_second = np.setdiff1d(observe([SMALL_SET[3]]).states, observe([World()]).states)
    assert np.any(both[0][only_second] != 1 / 3)  # it learned in the second world's own states


def test_the_environment_draws_a_training_world_for_each_episode():
    worlds = [[(1, 3)], [(2, 5), (5, 2)], []]
    env = gymnasium.make(ENV_ID, worlds=worlds)
    check_env(env.unwrapped)
    seen = [env.reset(seed=i)[1]["world"] for i in range(60)]
    assert set(seen) == {0, 1, 2}
    _, info = env.reset(seed=3)
    assert env.unwrapped.world == World(tuple(worlds[info["world"]]))
    steps = [env.step(0)[4]["state"] for _ in range(20)]
    states = set(observe([env.unwrapped.world]).states.tolist())
    assert set(steps) <= states
    one = BlockworldEnv(worlds=[[(1, 3)]])
    plain = BlockworldEnv(world=[(1, 3)])
    for e in (one, plain):
        e.reset(seed=9)
    assert [one.step(a)[0].tolist() for a in (0, 1, 2, 0)] == [plain.step(a)[0].tolist() for a in (0, 1, 2, 0)]


# --- Words, plots and the chapter --------------------------------------------------------------------

def test_gap_phrases():
    assert prose.gap_phrase(1.0) == "closes the whole gap"
    assert prose.gap_phrase(0.6) == "closes 60% of the gap"
    assert prose.gap_phrase(0.0) == "closes none of the gap"
    assert prose.gap_phrase(-0.25).startswith("falls below the best single world by 25%")
    assert "no gap" in prose.gap_phrase(float("nan"))
    verdict = prose.several_verdict({"one_block_ceiling": 18.0, "one_block_best_single": 14.0,
                                     "one_block_several": 16.0, "one_block_gradient": 13.0, "one_block_worlds": 64})
    assert "several-environments policy closes 50% of the gap" in verdict
    assert "gradient policy falls below the best single world by 25% of the gap" in verdict


def test_counts_and_starts_read_in_the_singular_and_plural():
    assert prose.count(1, "step") == "1 step" and prose.count(4, "step") == "4 steps"
    assert prose.ascent_starts(0) == "from the uniform policy alone"
    assert prose.ascent_starts(1).endswith("1 random one") and prose.ascent_starts(2).endswith("2 random ones")
    assert prose.gradient_starts([17.0]) == "its one start"
    assert prose.gradient_starts([17.0, 16.5]) == "the best of its 2 starts: 17.000, 16.500"


def test_the_q_learning_summary_counts_where_it_is_below():
    import pandas as pd
    rows = [{"method": k, "m": m, "quantity": "test", "mean": u, "low": u - 1, "high": u + 1}
            for k, us in (("q-learning", (1.0, 3.0)), ("several", (2.0, 2.5))) for m, u in zip((1, 2), us)]
    table = pd.DataFrame(rows)
    assert "highest at m = 2: 3.000 (2.000 to 4.000)" in prose.q_learning_summary(table, 100)
    assert "at 1 of the 2 training set sizes" in prose.q_learning_summary(table, 100)
    above = table.assign(mean=np.where(table.method == "several", 0.0, table["mean"]))
    assert "at none of the 2 training set sizes" in prose.q_learning_summary(above, 100)
    below = table.assign(mean=np.where(table.method == "several", 9.0, table["mean"]))
    assert "at every one of the 2 training set sizes" in prose.q_learning_summary(below, 100)


def test_the_full_curve_is_the_chapters_parameters_and_the_page_says_what_it_ran():
    from robo.book.chapters import chapter
    declared = {p.name: p for p in chapter("several-environments").parameters}
    assert set(sx.FULL_CURVE) <= set(declared)
    for name, value in sx.FULL_CURVE.items():
        assert declared[name].check(str(value)) is not None and value != declared[name].default
    command = sx.full_command()
    assert command.startswith("robo reproduce --only several-environments -p ")
    assert all(f"-p {k} {v}" in command for k, v in sx.FULL_CURVE.items())
    page = {k: declared[k].default for k in sx.FULL_CURVE}
    scope = prose.curve_scope(page, sx.FULL_CURVE, command)
    assert f"m up to {page['max_train_worlds']} in {page['draws']} draws" in scope and f"`{command}`" in scope
    assert "(20,000 steps per Q-learner)" in scope
    full = {**sx.FULL_CURVE, "curve_methods": ",".join(reversed(sx.FULL_CURVE["curve_methods"].split(",")))}
    assert prose.curve_scope(full, sx.FULL_CURVE, command).startswith("This page runs the full curve: m up to 256")
    without_q = prose.curve_scope({**page, "curve_methods": "several"}, sx.FULL_CURVE, command)
    assert "with several, so that" in without_q


def test_plots_return_axes():
    import matplotlib
    matplotlib.use("Agg")
    table = sx.one_family("random:1:4:0", (), restarts=0)
    assert plots.several_comparison(table) is not None
    curve = sx.train_test_curve("random:2:6:0", (1, 2), 2, methods=("several",))
    iv = sx.curve_intervals(curve, resamples=50)
    assert plots.train_test(iv, "several") is not None and plots.methods_by_m(iv, "gap") is not None
    assert plots.selection_curves(sx.choose_training_set("random:1:4:0", 2, 2)) is not None
    import pandas as pd
    steps = pd.DataFrame({"step": ["natural"] * 3, "iteration": [0, 1, 2], "utility": [1.0, 2.0, 2.5]})
    assert plots.ascent_histories(steps) is not None


def test_the_chapter_writes_the_one_block_results(small_book):
    results = json.loads((small_book / "book" / "results" / "several-environments.json").read_text())
    for key in ("one_block_ceiling", "one_block_best_single", "one_block_several", "one_block_gradient"):
        assert isinstance(results[key], float)
    assert results["one_block_ceiling"] == pytest.approx(several.optimal_utilities(ONE_BLOCK).mean(), abs=1e-9)
    assert round(results["one_block_best_single"], 3) == 14.873
    assert results["one_block_best_single"] < results["one_block_several"] <= results["one_block_ceiling"]
    intro = json.loads((small_book / "book" / "results" / "intro.json").read_text())
    assert intro["several_verdict"] == prose.several_verdict(results)
    html = (small_book / "_build" / "html" / "book" / "several-environments.html").read_text()
    assert "curve.png" in html and f"policy closes {results['several_gap_closed']:.0%} of the gap" in html
    scorecard = (small_book / "book" / "scorecard.csv").read_text()
    assert "one_block_several" not in scorecard and "several-environments" not in scorecard


@pytest.mark.long
def test_reproduce_with_another_gamma_recomputes_the_results(rerun):
    root, done = rerun.root, rerun.done
    assert FAILED in done.stderr, done.stderr[-2000:]  # the chapter made to fail, and no other
    results = json.loads((root / "book" / "results" / "several-environments.json").read_text())
    assert results["parameters"]["gamma"] == 0.9
    ceiling = several.optimal_utilities(ONE_BLOCK, Readings(gamma=0.9)).mean()
    assert results["one_block_ceiling"] == pytest.approx(ceiling, abs=1e-9)
    t = several.training_set(ONE_BLOCK, Readings(gamma=0.9))
    assert results["one_block_best_single"] == pytest.approx(several.best_single(t).utility, abs=1e-9)
    assert results["one_block_several"] == pytest.approx(sx.train(t, "several").utility, abs=1e-9)
