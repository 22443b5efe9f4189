"""Means with intervals over seeds and paired differences (known answers)."""

from __future__ import annotations

import math

import pytest

from study import stats


def test_mean_ci_is_students_interval():
    s = stats.mean_ci([1.0, 2.0, 3.0, None])
    t975_df2 = 0.95 / math.sqrt(2 * 0.975 * 0.025)  # Student's t with 2 degrees of freedom in closed form
    half = t975_df2 / math.sqrt(3)  # t(0.975, 2) * s / sqrt(n), s = 1
    assert (s["n"], s["n_missing"], s["mean"], s["std"]) == (3, 1, 2.0, 1.0)
    assert s["lo"] == pytest.approx(2.0 - half, rel=1e-12) and s["hi"] == pytest.approx(2.0 + half, rel=1e-12)
    assert stats.mean_ci([5.0])["lo"] is None and stats.mean_ci([None])["mean"] is None
    assert stats.fmt_ci(stats.mean_ci([1.0, 2.0, 3.0, None]), "{:.2f}", total=4) == "2.00 [-0.48, 4.48] (3/4)"


def test_paired_difference_cancels_what_both_share():
    a = [10.0, 20.0, 30.0, 40.0]
    b = [9.0, 19.0, 29.0, 39.0]  # a - b = 1 on every draw: zero-width interval although a and b vary widely
    d = stats.paired_difference(a, b)
    assert (d["mean"], d["lo"], d["hi"]) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="equal lengths"):
        stats.paired_difference([1.0], [1.0, 2.0])


def test_monte_carlo_pairs_runs_by_sample():
    recs = []
    for i in range(4):
        for c, off in (("abhsmc", 0.0), ("bhsmc", 0.5)):
            recs.append({"sample": i, "trajectory": "line", "controller": c, "success": c == "abhsmc" or i < 2,
                         "final_window_max_error_m": i + off, "iae_position_m_s": 1.0, "settling_time_s": None})
    (name, e), = stats.monte_carlo_paired(recs).items()
    assert name == "abhsmc − bhsmc" and e["pairs"] == 4
    assert e["success"]["mean"] == 0.5  # 4/4 against 2/4 successes on the same draws
    assert e["final_window_max_error_m"]["mean"] == -0.5 and e["final_window_max_error_m"]["lo"] == -0.5
    assert e["settling_time_s"]["n"] == 0
