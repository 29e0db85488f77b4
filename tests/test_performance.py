"""Reading and drawing the benchmark results (robo.book.performance)."""
import json

import matplotlib
import pandas as pd
import pytest

from robo.book.performance import STAGES, load_results
from robo.book.plots import scaling as plot_scaling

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


def committed():
    from robo.book.performance import evaluation_numbers, two_block_numbers, value_iteration_numbers
    tables, machine = load_results()
    numbers = {**two_block_numbers(tables), **value_iteration_numbers(tables), **evaluation_numbers(tables)}
    return tables, machine, numbers


def test_the_page_numbers_are_read_from_the_committed_tables():
    tables, _, n = committed()
    sym = tables["two_block_symmetry"].set_index("stage")
    assert n["cli_s"] == sym.loc["robo rank --family two-block --json", "robo_s"]
    ev = tables["evaluation"]
    assert n["small_pairs"] == ev.pairs.min() and n["big_pairs"] == ev.pairs.max()
    assert n["small_pairs"] < n["mid_pairs"] < n["big_pairs"]
    low = ev[ev.method.str.contains("low-rank")].set_index("pairs").speedup_vs_loop
    assert (n["lowrank_small"], n["lowrank_mid"], n["lowrank_big"]) == (low[n["small_pairs"]], low[n["mid_pairs"]],
                                                                       low[n["big_pairs"]])
    vi = tables["value_iteration"]
    assert n["pmdp_same_speedup"] == vi[vi.implementation.str.contains("robo's number of sweeps")].robo_speedup.item()


def test_target_table_says_met_or_not_from_the_numbers():
    from robo.book.performance import GOALS as TARGETS
    from robo.book.performance import missed_bounds, target_table
    _, machine, n = committed()
    table = target_table(n, machine)
    assert len(table) == len(TARGETS) + 1 and set(table.met) <= {"yes", "no"}
    for t, row in zip(TARGETS, table.itertuples()):
        assert row.met == ("yes" if t.met(n[t.measured]) else "no")
    fast = {**n, "cli_s": 30.0, "lowrank_small": 25.0, "lowrank_mid": 25.0, "lowrank_big": 25.0, "pmdp_speedup": 6.0}
    changed = target_table(fast, machine).set_index("target").met
    assert changed.iloc[0] == "no" and changed.iloc[3] == "yes" and changed.iloc[6] == "yes"
    assert target_table(n, {}).met.iloc[-1] == "no"  # no answer check recorded: not met
    # bounds: only for what is missed, with the numbers
    text = missed_bounds(target_table(fast, machine), fast, median_k=17)
    assert "Batched evaluation" not in text and "pymdptoolbox" not in text and "Also missed" in text
    slow = {**n, "lowrank_small": 9.0, "lowrank_mid": 15.0, "lowrank_big": 18.0, "pmdp_speedup": 3.0}
    text = missed_bounds(target_table(slow, machine), slow, median_k=17, large_gflops=10.0)
    gflops = slow["lowrank_big_rate"] * (2 / 3 * 17 ** 3 + 2 * 17 ** 2) / 1e9
    assert "9.0×, 15.0× and 18.0×" in text and f"{gflops:.2f} GFLOP/s" in text and "10.0 GFLOP/s" in text
    assert "The ratio grows with the pair set" in text and f"{slow['pmdp_sweeps']:.0f} sweeps" in text
    assert f"short of 20× on {slow['small_pairs']:,}, {slow['mid_pairs']:,} and {slow['big_pairs']:,} pairs" in text
    some = {**slow, "lowrank_mid": 25.0, "lowrank_big": 30.0}
    assert f"short of 20× on {some['small_pairs']:,} pairs." in missed_bounds(target_table(some, machine), some, 17)
    done = {**n, "lowrank_small": 25.0, "lowrank_mid": 25.0, "lowrank_big": 25.0, "pmdp_speedup": 6.0}
    assert missed_bounds(target_table(done, machine), done, median_k=17) == ""


def test_bench_run_and_method_verdict():
    from robo.book.performance import bench_run, lu_flops, method_verdict
    machine = {"runs": {"a": {"date": "2026-12-14T01:00", "commit": "abcdef123"},
                        "b": {"date": "2026-12-13T05:00", "commit": "abcdef999"}}}
    assert bench_run(machine) == {"date": "2026-12-13", "commit": "abcdef1, abcdef9"}
    assert bench_run({}) == {"date": "unknown", "commit": "unknown"}
    ev = pd.DataFrame({"pairs": [10, 10, 10, 99], "method": [
        "plain loop", "robo.engine.batch.cross_utilities(method='low-rank')",
        "robo.engine.batch.cross_utilities(method='dense')",
        "robo.engine.batch.cross_utilities(method='dense')"], "speedup_vs_loop": [1.0, 5.0, 0.5, 50.0]})
    assert method_verdict({"evaluation": ev}) == ("The low-rank method, the fastest of them here, is the default. "
                                                  "Slower than the plain loop: dense.")
    assert "not the fastest here: dense" in method_verdict({"evaluation": ev.assign(speedup_vs_loop=[1, 2, 3, 0])})
    assert lu_flops(3) == pytest.approx(2 / 3 * 27 + 18)
    from robo.book.performance import solve_gflops
    assert solve_gflops(n=50, repeats=1) > 0
