"""The sensitivity study's bisection of the squeeze loop's boundary in M_m
(``app.studies.sensitivity``: ``next_probe``, ``bracket``, ``boundary_table``) on a
synthetic stability oracle: it closes to +-2 % with a run on each side, steps out when its
start does not bracket the boundary, and says "agrees" only when the bracket holds M_m*."""

from __future__ import annotations

import json
import math

import pytest

from dualarm_drake.app.studies import sensitivity as S
from dualarm_drake.report.study_report import sensitivity_boundary_markdown
from tests.conftest import ROOT


def _bisect(true_limit: float, start: list[float], tol: float = 0.02,
            max_runs: int = 12) -> list[tuple[float, bool]]:
    """The series' points when run M_m is stable iff M_m > ``true_limit``."""
    points = [(M, M > true_limit) for M in start]
    while (M := S.next_probe(points, tol, max_runs)) is not None:
        points.append((M, M > true_limit))
    return points


def _table(study, rows):
    return S.boundary_table(study, S.boundary_records(rows))


def _rows(points, M_star: float, K: float = 5.0, label: str = "1 ms") -> list[dict]:
    """Rows as the runner hands them to ``analyze``: a stable run completes and ends at its
    target, an unstable one is stopped by the guard."""
    out = []
    for n, (M, ok) in enumerate(points):
        metrics = ({"complete": True, "fI_final_N": 15.0, "fI_target_N": 15.0} if ok else
                   {"complete": False, "fI_final_N": 250.0, "fI_target_N": 15.0})
        out.append({"name": f"bnd_{n}", "group": "boundary", "boundary": label, "K_eId": K,
                    "M_m": M, "B_m": 100.0, "M_m_star": M_star, "r_c": K * 9.54 / M_star,
                    "series": f"b0_K{K:g}", "probe": n, "metrics": metrics})
    return out


@pytest.mark.parametrize("true_limit", [21.84, 20.0, 23.9])
def test_bisection_closes_to_two_percent_with_both_sides_observed(true_limit):
    points = _bisect(true_limit, [21.84 * 0.9, 21.84 * 1.1])
    lo, hi, inconsistent = S.bracket(points)
    assert lo is not None and hi is not None and not inconsistent
    assert lo < true_limit < hi  # both sides observed, around the oracle's boundary
    assert (hi - lo) / (hi + lo) <= 0.02
    assert len(points) <= 7  # 2 start runs, then halving a 20 % bracket in log M_m


def test_bisection_steps_out_when_the_start_does_not_bracket():
    # The true boundary at twice the derived one: both start runs unstable.
    points = _bisect(43.7, [19.7, 24.0])
    lo, hi, _ = S.bracket(points)
    assert lo < 43.7 < hi and (hi - lo) / (hi + lo) <= 0.02
    below = _bisect(9.0, [19.7, 24.0])  # both start runs stable
    lo, hi, _ = S.bracket(below)
    assert lo < 9.0 < hi and (hi - lo) / (hi + lo) <= 0.02


def test_bisection_stops_at_max_runs():
    points = _bisect(21.84, [1.0, 1.1], max_runs=4)
    assert len(points) == 4
    assert S.next_probe(points, 0.02, 4) is None


def test_agrees_only_when_the_bracket_holds_the_derived_limit():
    study = S.Sensitivity(boundaries=[S.Boundary(label="1 ms", K_eId=[5.0])])
    points = _bisect(21.84, [19.66, 24.02])
    (right,) = _table(study, _rows(points, M_star=21.84))
    assert right["agrees"] and right["both_sides"] and right["closed"]
    assert right["largest_unstable_M_m"] < 21.84 <= right["smallest_stable_M_m"]
    # A derived limit 5 % off (what the rule r < 2 would predict, 23.9 kg) lies outside the
    # +-2 % bracket of the same runs: "no".
    (wrong,) = _table(study, _rows(points, M_star=23.9))
    assert not wrong["agrees"] and wrong["closed"]
    # One side never observed (every run stable): not "agrees", whatever M_m*.
    (open_,) = _table(study, _rows([(30.0, True), (40.0, True)], M_star=21.84))
    assert not open_["agrees"] and not open_["both_sides"] and open_["half_width"] is None
    # A stable run below an unstable one is flagged and not counted as agreement.
    odd = [(18.0, True), (21.0, False), (22.5, True)]
    (flagged,) = _table(study, _rows(odd, M_star=21.84))
    assert flagged["inconsistent"] and not flagged["agrees"]
    assert "stable below an unstable point" in S._boundary_headline(flagged)["agrees"]


def test_the_series_start_either_side_of_the_derived_limit():
    series = S.Series(0, "1 ms", 5.0, 100.0, 21.84, 2.18, "{}")
    lo, hi = series.start()
    assert lo < 21.84 < hi and math.isclose(hi / lo, 1.1 / 0.9)
    assert S.Series(0, "10 ms", 5.0, 100.0, math.inf, 0.0, "{}").start() == []


def test_the_committed_boundaries_agree_and_the_docs_table_is_the_json():
    """docs/study_sensitivity.json: >= 4 K_eId at 1 ms, one crossing the one-at-a-time M_m
    grid, each series closed to +-2 % with a run on each side; docs/studies.md's table is
    the JSON's, not a copy by hand."""
    summary = json.loads((ROOT / "docs/study_sensitivity.json").read_text())
    rows = summary["boundaries"]
    one_ms = [b for b in rows if b["boundary"] == "1 ms"]
    assert len(one_ms) >= 4 and any(b["boundary"] == "10 ms" for b in rows)
    for b in rows:
        assert b["both_sides"] and b["closed"] and b["half_width"] <= 0.02
        lo, hi = b["largest_unstable_M_m"], b["smallest_stable_M_m"]
        assert b["agrees"] == (lo < b["M_m_star_kg"] <= hi and not b["inconsistent"])
        assert b["runs"] == len(b["points"])
    grid = sorted(float(p["M_m"]) for p in summary["points"] if p["varied"] == "M_m")
    assert any(b["K_eId"] == summary_nominal_K(summary) and
               any(a < b["M_m_star_kg"] < c for a, c in zip(grid, grid[1:], strict=False))
               for b in one_ms)
    # The table is a function of the points: remade from their records, it is the same.
    records = [p["record"] for p in summary["points"] if "record" in p]
    study = S.Sensitivity(boundaries=[S.Boundary(label=b["boundary"]) for b in rows[:1]])
    assert S.boundary_table(study, records) == rows
    page = (ROOT / "docs/studies.md").read_text()
    start = page.index("<!-- sensitivity boundary: from docs/study_sensitivity.json -->\n")
    end = page.index("\n<!-- end sensitivity boundary -->")
    embedded = page[start:end].split("\n", 1)[1]
    assert embedded == sensitivity_boundary_markdown(summary), \
        "docs/studies.md's boundary table differs from docs/study_sensitivity.json"


def summary_nominal_K(summary: dict) -> float:
    """The K_eId the one-at-a-time M_m runs hold (their points' K_eId)."""
    (K,) = {float(p["K_eId"]) for p in summary["points"] if p["varied"] == "M_m"}
    return K
