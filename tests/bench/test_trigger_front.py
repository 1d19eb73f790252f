"""bench/trigger_front.py's pure parts: the Pareto front, dominance with its margin, the rule
that picks the configuration closest to the budget, and the per-point cache key."""

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _module():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("trigger_front", BENCH / "trigger_front.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(BENCH))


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
