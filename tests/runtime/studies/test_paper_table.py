"""Table 4's rows: the paper's count beside the run's count per follower, the run's total apart."""

from zenform.cli.sim import table4
from zenform.runtime.studies.paper_table import (
    PAPER_TABLE4,
    ROW_NAMES,
    follower_counts,
    per_follower_text,
    table4_rows,
)

METRICS = {"convergence_time": 1.073, "mean_trigger_interval": 0.0020751, "triggers_total": 57827,
           "triggers_per_agent": [13720, 13687, 15184, 15236]}


def test_the_count_per_follower_is_the_mean_and_range_of_triggers_per_agent():
    assert follower_counts(METRICS) == (14456.75, 13687, 15236)
    assert per_follower_text(METRICS) == "14,457 (13,687-15,236)"
    assert follower_counts({"triggers_total": 3}) is None and per_follower_text({}) is None


def test_the_papers_count_sits_in_the_per_follower_row_and_the_total_has_none():
    rows = {name: row for name, *row in table4_rows(METRICS, "fixed_time")}
    per, total = ROW_NAMES["triggers_per_follower"], ROW_NAMES["triggers_total"]
    assert rows[per][:2] == ["14,457 (13,687-15,236)", 1265]
    assert rows[per][2] == 14456.75 / 1265                     # the ratio of the mean, not of the text
    assert rows[total] == [57827, None, None]
    finite = {name: row for name, *row in table4_rows(METRICS, "finite_time")}
    assert finite[per][1] == PAPER_TABLE4["triggers_per_follower"][1] == 1667


def test_compare_table_prints_both_counts_with_the_paper_beside_the_per_follower_one():
    lines = table4(METRICS, METRICS).splitlines()
    (per,) = [ln for ln in lines if ln.startswith("| Triggering events per follower")]
    (total,) = [ln for ln in lines if ln.startswith("| Total triggering events, all followers")]
    assert per.split(" | ")[1:] == ["14,457 (13,687-15,236)", "1265", "14,457 (13,687-15,236)", "1667 |"]
    assert total.split(" | ")[1:] == ["57827", "-", "57827", "- |"]
    assert len(lines) == 2 + len(ROW_NAMES)
