"""The paper's test cases 6.1-6.3 (Kieffer et al. 2000) and `hilloc sivia`'s JSON contract."""

import json

import numpy as np

from hilloc.cli import main
from hilloc.intervals.cases import HEADING_PERIOD, case, omne


def test_case_1_one_small_set_around_the_truth():
    problem = case(1)
    paving = problem.solve()
    assert paving.contains(problem.truth)
    assert paving.components(HEADING_PERIOD) == 1
    lo, hi = paving.hull()
    assert (hi - lo)[:2].max() < 0.5 and hi[2] - lo[2] < 0.1


def test_case_1_same_set_with_any_combination_of_tests():
    problem = case(1)
    full = problem.solve()
    for switches in ({"in_room": False, "leg_in": False}, {"masked": False}):
        other = problem.solve(**switches)
        assert other.contains(problem.truth)
        assert abs(other.volume_outer - full.volume_outer) <= 0.5 * full.volume_outer


def test_case_2_two_disconnected_subsets_one_with_the_truth():
    problem = case(2)
    paving = problem.solve()
    assert paving.contains(problem.truth)
    assert paving.components(HEADING_PERIOD) == 2


def test_case_3_empty_below_the_outlier_count_and_holding_the_truth_at_it():
    problem = case(3)
    assert problem.outliers == 6
    assert problem.solve(q=5).is_empty
    at_six = problem.solve(q=6)
    assert at_six.contains(problem.truth)


def _sorted_boxes(lo, hi):
    order = np.lexsort(np.c_[lo, hi].T)
    return lo[order], hi[order]


def test_omne_from_the_previous_leaves_gives_the_sets_of_searches_from_scratch():
    """Outer (and inner) sets box for box; the later searches test fewer boxes."""
    for number, eps, q_max in ((3, 0.2, 6), (1, 0.3, 2)):
        problem = case(number)
        chained = list(omne(problem, eps, q_max, stop_when_nonempty=False))
        for q, paving in chained:
            scratch = problem.solve(q, eps)
            for kind in ("outer", "inner"):
                got = _sorted_boxes(getattr(paving, f"{kind}_lo"), getattr(paving, f"{kind}_hi"))
                want = _sorted_boxes(getattr(scratch, f"{kind}_lo"), getattr(scratch, f"{kind}_hi"))
                assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True)), (number, q, kind)
            if q > 0:
                assert paving.tested_boxes < scratch.tested_boxes
        assert any(len(p.outer_lo) for _, p in chained)


def test_cli_writes_exactly_the_issues_json_keys(tmp_path, capsys):
    out = tmp_path / "case1.json"
    assert main(["sivia", "--case", "1", "--json", str(out), "--rrd", str(tmp_path / "case1.rrd")]) == 0
    data = json.loads(out.read_text())
    assert list(data) == ["case", "eps", "q", "truth_inside", "boxes_outer", "boxes_inner", "volume_outer",
                          "components", "time_s"]  # fmt: skip
    assert data["case"] == 1 and data["eps"] == 0.04 and data["q"] == 0 and data["truth_inside"] is True
    assert data["components"] == 1 and data["boxes_outer"] > 0
    assert (tmp_path / "case1.rrd").stat().st_size > 0
    assert "bounding box" in capsys.readouterr().out
