"""Reading and drawing the benchmark results (robo.performance)."""
import json

import matplotlib
import pandas as pd
import pytest

from robo.performance import STAGES, load_results, plot_scaling

matplotlib.use("Agg")


def scaling_table():
    rows = [{"family": f, "pairs": p, "stage": s, "seconds": p * 1e-5 * (i + 1)}
            for f, p in (("one-block", 160), ("two-block", 142336)) for i, s in enumerate(STAGES)]
    return pd.DataFrame(rows)


def test_plot_scaling_draws_one_line_per_stage():
    ax = plot_scaling(scaling_table())
    assert [line.get_label() for line in ax.get_lines()] == list(STAGES)
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert list(ax.get_lines()[0].get_xdata()) == [160, 142336]


def test_plot_scaling_names_missing_columns():
    with pytest.raises(ValueError, match="lacks columns"):
        plot_scaling(scaling_table().drop(columns="seconds"))


def test_load_results_reads_the_tables_and_the_machine(tmp_path):
    scaling_table().to_csv(tmp_path / "scaling.csv", index=False)
    (tmp_path / "machine.json").write_text(json.dumps({"machine": {"cpu_count": 2}}))
    tables, machine = load_results(tmp_path)
    assert list(tables) == ["scaling"] and len(tables["scaling"]) == 6
    assert machine["machine"]["cpu_count"] == 2
