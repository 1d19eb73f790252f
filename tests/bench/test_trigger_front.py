"""bench/trigger_front.py's pure parts: the Pareto front, dominance with its margin, the rule
that picks the configuration closest to the budget, and the per-point cache key."""

import sys

from tests.bench import BENCH, load_bench


def _module():
    return load_bench("trigger_front.py", "trigger_front")


tf = _module()


def _point(msgs, late, family="model", label="x"):
    return {"family": family, "label": label, "msgs": msgs, "late": late}


def _row(seed, broadcasts, conv, post):
    return {"seed": seed, "error": "", "triggers_total": broadcasts, "convergence_time": conv,
            "mean_abs_error_post": post}


def test_pareto_keeps_only_points_nothing_beats_on_both_axes():
    pts = [_point(10, 1e-2, label="a"), _point(20, 1e-3, label="b"), _point(30, 2e-3, label="c"),
           _point(40, 5e-4, label="d")]
    assert [p["label"] for p in tf.pareto(pts)] == ["a", "b", "d"]


def test_dominance_needs_no_more_messages_and_a_clearly_lower_late_error():
    periodic = _point(20.8, 1e-3, family="periodic")
    same = _point(20.8, 0.99e-3, label="equal within the margin")
    more = _point(21.0, 1e-4, label="more messages")
    better = _point(13.0, 5e-4, label="better")
    assert [d["label"] for d in tf.dominators(periodic, [same, more, better])] == ["better"]


def test_closest_needs_every_seed_accurate_and_takes_the_fewest_broadcasts_on_seed_0():
    def summary(label, rows):
        return {"family": "model", "label": label, "seed_rows": rows, "seed0": rows[0], "failed": 0}

    good = summary("good", [_row(0, 3000, 1.4, 1.0e-3), _row(1, 3100, 1.45, 1.1e-3)])
    one_seed = summary("seed 0 only", [_row(0, 2000, 1.4, 1.0e-3), _row(1, 2000, 1.6, 1.0e-3)])
    cheaper = summary("cheaper", [_row(0, 2900, 1.5, 1.2e-3), _row(1, 5000, 1.2, 1.0e-3)])
    assert tf.closest([good, one_seed, cheaper])["label"] == "cheaper"
    assert tf.closest([one_seed]) is None
    assert tf.in_budget(_row(0, 2530, 1.5, 1.2e-3)) and not tf.in_budget(_row(0, 2531, 1.0, 1e-4))


def test_the_cache_key_names_condition_overrides_seed_and_duration():
    key = tf.point_key("nominal", {"trigger.eps_x": 0.003}, 0, None)
    assert key == tf.point_key("nominal", {"trigger.eps_x": 0.003}, 0, None)
    others = {tf.point_key("loss20", {"trigger.eps_x": 0.003}, 0, None),
              tf.point_key("nominal", {"trigger.eps_x": 0.004}, 0, None),
              tf.point_key("nominal", {"trigger.eps_x": 0.003}, 1, None),
              tf.point_key("nominal", {"trigger.eps_x": 0.003}, 0, 4.0)}
    assert key not in others and len(others) == 4


def test_the_economical_configuration_is_in_the_grid_and_in_the_shipped_scenario():
    from zenform.agents.scenario import load_scenario

    root = BENCH.parent
    (ov,) = [ov for fam, label, ov in tf.CONFIGS if (fam, label) == tf.ECONOMICAL]
    shipped = load_scenario(root / "scenarios" / "paper-economical.toml").resolved
    built = load_scenario(root / tf.SCENARIO, tf._sets("nominal", ov, None)).resolved
    assert shipped["trigger"] == built["trigger"]
    assert shipped["controller"] == built["controller"]


def _summary(label, rows):
    for r in rows:
        r.update(broadcasts_per_second=r["triggers_total"] / 30, clock_messages_per_second=4063.0,
                 mean_abs_error_late=1.1e-3)
    return dict(tf.summarise("dynamic (model basis)", label, rows), failed=0)


def test_the_report_gives_each_count_per_follower_beside_the_total():
    summary = [_summary("x", [_row(0, 3154, 1.454, 1.16e-3), _row(1, 3150, 1.49, 1.18e-3)]),
               _summary("y", [_row(0, 2600, 1.6, 1.0e-3)])]
    assert summary[0]["per_follower"] == summary[0]["broadcasts"] / 4 == 3152 / 4
    text = tf.report("nominal", summary)
    header = text.splitlines()[2]
    (line,) = [ln for ln in text.splitlines() if ln.startswith("| dynamic (model basis) | x |")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    at = [c.strip() for c in header.strip("|").split("|")].index("per follower (30 s)")
    assert cells[at - 1:at + 1] == ["3152", "788"]
    assert "1,265 broadcasts per follower in 30 s (42.2 msgs per agent per s)" in text
    assert "2,530 broadcasts in total, 632.5 per follower" in text
    assert "3154 broadcasts on seed 0 (788 per follower)" in text     # 788.5, rounded half to even
    assert "seed 0: 2600 broadcasts (650 per follower), conv 1.600 s" in text


def test_the_figure_draws_the_papers_rate_per_follower(tmp_path):
    sys.path.insert(0, str(BENCH))
    try:
        import trigger_front_plot as plot
    finally:
        sys.path.remove(str(BENCH))
    assert plot.PAPER_RATE == 1265 / 30 and plot.BUDGET_RATE == 2530 / 30 / 4
    point = {"family": "model", "label": "x", "msgs": 26.3, "late": 1.1e-3, "conv": 1.4, "seeds": 1}
    plot.plot_front({"nominal": [point]}, str(tmp_path / "front.png"), tf.pareto)
    assert (tmp_path / "front.png").stat().st_size > 1000
