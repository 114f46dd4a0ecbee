"""Latent correspondence: the polynomial pruning equals brute-force enumeration of matchings."""

import itertools

from hypothesis import given
from hypothesis import strategies as st

from hilloc.estimators import prune


def enumerate_matchings(candidates, n_markers, clutter, all_markers):
    """Every feasible matching, by brute force: detection q -> marker or None (clutter)."""
    n_q = len(candidates)
    options = [[j for j in range(n_markers) if candidates[q][j]] + ([None] if clutter else []) for q in range(n_q)]
    out = []
    for choice in itertools.product(*options):
        used = [j for j in choice if j is not None]
        if len(used) != len(set(used)):
            continue
        if all_markers and len(set(used)) != n_markers:
            continue
        out.append(choice)
    return out


@st.composite
def problems(draw):
    n_markers = draw(st.integers(1, 5))
    n_q = draw(st.integers(0, 5))
    density = draw(st.sampled_from([0.3, 0.6, 0.9]))
    matrix = [[draw(st.floats(0, 1)) < density for _ in range(n_markers)] for _ in range(n_q)]
    clutter = draw(st.booleans())
    all_markers = draw(st.booleans()) or clutter
    return matrix, n_markers, clutter, all_markers


@given(problems())
def test_pruning_matches_enumeration(problem):
    matrix, n_markers, clutter, all_markers = problem
    matchings = enumerate_matchings(matrix, n_markers, clutter, all_markers)
    result = prune(matrix, n_markers, clutter, all_markers)
    if not matchings:
        assert result is None
        return
    assert result is not None
    for q in range(len(matrix)):
        used = {m[q] for m in matchings if m[q] is not None}
        assert set(result.survivors[q]) == used
        assert result.detection_certain[q] == all(m[q] is not None for m in matchings)
    for j in range(n_markers):
        assert result.marker_certain[j] == all(j in m for m in matchings)


def test_paper_example():
    """Sec. 5.4: two detections, four markers; the feasible matchings are (3, 1) and (3, 4)."""
    c = [[0, 0, 1, 0], [1, 0, 1, 1]]
    result = prune(c, 4)
    assert result.survivors == ((2,), (0, 3))
    assert result.marker_certain == (False, False, True, False)


def test_eight_identical_markers_stay_polynomial():
    """8 markers all plausible for 8 detections: 8! = 40320 matchings, but the pruning solves
    at most 1 + 64 + 8 + 8 feasibility problems."""
    n = 8
    full = [[True] * n for _ in range(n)]
    result = prune(full, n)
    assert result.pair_count == n * n
    assert all(result.marker_certain)
    assert result.problems_solved <= 1 + n * n + n + n
    # A single forced pair removes its row and column from every other detection.
    forced = [row[:] for row in full]
    forced[0] = [j == 5 for j in range(n)]
    result = prune(forced, n)
    assert result.survivors[0] == (5,)
    assert all(5 not in result.survivors[q] for q in range(1, n))
    assert result.pair_count == 1 + (n - 1) * (n - 1)


def test_infeasible_detection_count():
    assert prune([[True], [True]], 1) is None  # two detections, one marker, no clutter
    assert prune([[True], [True]], 1, clutter=True, all_markers_detected=True) is not None
