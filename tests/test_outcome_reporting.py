"""Exhausted episodes are counted apart in results.csv and the tables, never as completed."""

from tbde.evaluation.report import table_markdown
from tbde.evaluation.sweep import RESULT_COLUMNS


def _row(method, map_id, time_s, completed=1, exhausted=0, truncated=0):
    return {"method": method, "team_size": "2", "comm_range_m": "5", "map_id": str(map_id), "run": "0",
            "time_s": str(time_s), "distance_m": str(time_s), "completed": str(completed),
            "exhausted": str(exhausted), "truncated": str(truncated)}


def test_the_table_counts_exhausted_and_truncated_apart_and_pairs_only_completed_episodes():
    assert {"completed", "exhausted", "truncated"} <= set(RESULT_COLUMNS)
    rows = [_row("nearest_frontier", 0, 10), _row("nearest_frontier", 1, 10), _row("nearest_frontier", 2, 10),
            _row("assignment", 0, 5), _row("assignment", 1, 3, completed=0, exhausted=1),
            _row("assignment", 2, 30, completed=0, truncated=1)]
    table = table_markdown(rows)
    line = next(x for x in table.splitlines() if x.startswith("| 2 | assignment |"))
    assert "| 3 | 33% (1 exhausted, 1 truncated) |" in line
    assert "5.0" in line and "0.500" in line  # mean time and time ratio over map 0 only
    nf = next(x for x in table.splitlines() if x.startswith("| 2 | nearest_frontier |"))
    assert "| 3 | 100% |" in nf
