"""Figures: each draws what it is given."""
import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from robo.book import plots  # noqa: E402


def test_transition_matrices_draw_one_panel_per_action():
    P = np.stack([np.eye(4), np.roll(np.eye(4), 1, 1), np.full((4, 4), 0.25)])
    fig = plots.transition_matrices(P)
    panels = [ax for ax in fig.axes if ax.images and ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["P(s' | forward, s)", "P(s' | left, s)", "P(s' | right, s)"]
    assert np.array_equal(panels[1].images[0].get_array(), P[1])


def test_utility_histogram_marks_each_value():
    ax = plots.utility_histogram(np.arange(10.0), {"a": 2.0, "b": 7.5})
    assert [line.get_xdata()[0] for line in ax.lines] == [2.0, 7.5]
    assert sum(p.get_height() for p in ax.patches) == 10


def test_policy_comparison_scatters_each_world_with_the_diagonal():
    table = pd.DataFrame({"deterministic": [1.0, 2.0, 5.0], "random_optimal": [1.5, 0.5, 4.0]})
    ax = plots.policy_comparison(table, "first")
    assert ax.collections[0].get_offsets().shape == (3, 2)
    assert list(ax.lines[0].get_xdata()) == [0.5, 5.0] and "first" in ax.get_xlabel()


def test_tie_breaking_draws_one_panel_per_number_with_the_printed_value():
    cross = pd.DataFrame({"key": ["x", "y"], "number": ["π0* in B2", "π2* in B0"], "published": [9.36, 19.264]})
    fig = plots.tie_breaking({"x": np.array([9.0, 9.5, 10.0]), "y": 19.264 + np.array([0, 1e-14, 3e-15])}, cross)
    assert [ax.lines[0].get_xdata()[0] for ax in fig.axes] == [9.36, 19.264]
    assert fig.axes[0].get_xlabel().startswith("π0* in B2")
