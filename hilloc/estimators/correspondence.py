"""Latent measurement-to-marker correspondence in polynomial time (Li et al. 2023, Sec. 5.4).

The paper enumerates every matching of one sensor's detections to the
identical markers (eq. 19-21; its reference code tries all n! permutations).
Here the matchings are never enumerated. Given the candidate matrix C of
eq. (17), ``prune`` finds, for every candidate pair (q, j), whether *some*
feasible matching uses it, and which detections and markers are matched in
*every* feasible matching, with O(|C|) bipartite matching problems.

Soundness (the estimator's guarantee rests on it): the true matching mu* is
feasible (Appendix B.2: each true pair passes test (17)). Hence

* every pair of mu* survives pruning, since mu* is a feasible matching that uses it;
* a detection q matched in every feasible matching is matched in mu*, to a
  marker among its survivors S(q), so the true sensor heading lies in
  the union over j in S(q) of eq. (19)'s interval for (q, j), and the true sensor
  position in the union of eq. (20)'s sets: intersecting these unions over such q
  is a superset of eq. (19)/(20)'s union over matchings of intersections;
* a marker j matched in every feasible matching (the set M^j of eq. 21) is
  measured in mu* by one of the detections whose survivors include j, so
  the union of their sets in eq. (21) contains it.

Feasible matchings: every detection is matched to a distinct marker unless
``clutter`` allows detections of no marker; every marker is matched if
``all_markers_detected``. A pair (q, j) is used by a feasible matching iff the
graph without q and j has a matching covering the detections that must be
covered, and (separately) one covering the markers that must be covered: by
the Mendelsohn-Dulmage theorem a bipartite graph has a matching covering a
set A of left vertices and a set B of right vertices iff it has one covering A
and one covering B.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Correspondence:
    """What survives of the candidate pairs (q, j) of one sensor's detections.

    ``survivors[q]`` are the markers detection q can still be of; ``detection_certain[q]``
    says q is of some marker in every feasible matching; ``marker_certain[j]`` says marker j
    is measured by some detection in every feasible matching (j in M^j of eq. 21).
    """

    survivors: tuple[tuple[int, ...], ...]
    detection_certain: tuple[bool, ...]
    marker_certain: tuple[bool, ...]
    #: How many feasibility problems (each at most two bipartite matchings) were solved:
    #: at most 1 + |C| + #detections + #markers, never the number of matchings.
    problems_solved: int = 0

    @property
    def pair_count(self) -> int:
        return sum(len(s) for s in self.survivors)


def prune(
    candidates: Sequence[Sequence[bool]],
    n_markers: int,
    clutter: bool = False,
    all_markers_detected: bool = False,
) -> Correspondence | None:
    """Prune the candidate matrix C (detections x markers) of eq. (17).

    Returns None when no feasible matching exists: the noise bounds, the sets or the
    detection assumptions were violated.
    """
    n_q = len(candidates)
    adjacency = [[j for j in range(n_markers) if candidates[q][j]] for q in range(n_q)]
    must_cover_detections = not clutter
    solved = 0

    def feasible(removed_q: set[int], removed_j: set[int]) -> bool:
        nonlocal solved
        solved += 1
        return _feasible(adjacency, n_markers, removed_q, removed_j, must_cover_detections, all_markers_detected)

    if not feasible(set(), set()):
        return None
    survivors = []
    for q in range(n_q):
        kept = tuple(j for j in adjacency[q] if feasible({q}, {j}))
        survivors.append(kept)
    if must_cover_detections:
        detection_certain = tuple(True for _ in range(n_q))
    else:
        detection_certain = tuple(bool(survivors[q]) and not feasible({q}, set()) for q in range(n_q))
    if all_markers_detected:
        marker_certain = tuple(True for _ in range(n_markers))
    else:
        marker_certain = tuple(any(j in s for s in survivors) and not feasible(set(), {j}) for j in range(n_markers))
    return Correspondence(tuple(survivors), detection_certain, marker_certain, solved)


def _feasible(
    adjacency: list[list[int]],
    n_markers: int,
    removed_q: set[int],
    removed_j: set[int],
    cover_detections: bool,
    cover_markers: bool,
) -> bool:
    """Whether the graph minus the removed vertices has a matching covering the remaining
    detections (if asked) and one covering the remaining markers (if asked)."""
    n_q = len(adjacency)
    left = [q for q in range(n_q) if q not in removed_q]
    if cover_detections and _max_matching(adjacency, left, removed_j, n_markers) < len(left):
        return False
    if cover_markers:
        markers = [j for j in range(n_markers) if j not in removed_j]
        reverse = [[q for q in left if j in adjacency[q]] for j in range(n_markers)]
        if _max_matching(reverse, markers, removed_q, n_q) < len(markers):
            return False
    return True


def _max_matching(adjacency: list[list[int]], left: list[int], banned_right: set[int], n_right: int) -> int:
    """Size of a maximum matching from ``left`` into the right vertices not banned (Kuhn)."""
    match_of_right = [-1] * n_right

    def augment(u: int, seen: list[bool]) -> bool:
        for w in adjacency[u]:
            if w in banned_right or seen[w]:
                continue
            seen[w] = True
            if match_of_right[w] == -1 or augment(match_of_right[w], seen):
                match_of_right[w] = u
                return True
        return False

    size = 0
    for u in left:
        if augment(u, [False] * n_right):
            size += 1
    return size
