"""Masked SIVIA as a batch paver (Kieffer et al. 2000, Sec. 5, Tables 2-3).

CLASSIFY and MASKSIVIA recurse over one box at a time; here every box of a level is processed
at once as rows of numpy arrays (a LIFO stack of batches of at most ``chunk`` boxes keeps memory
bounded). Each box carries its mask row (Sec. 5.1) and a heap id (root 1, children 2k and 2k+1),
so the merge of Table 2 (two stored siblings become their parent) is done after the search,
level by level. An optional contractor shrinks boxes before they are tested (it must be sound:
it removes only points that fail the test).

Result: the inner boxes (the test is 1 on all of them) and the boundary boxes (undecided and
narrower than eps); their union is the outer approximation S^ of Table 2, which contains every
configuration that passes the test.

A search can go on from another one's leaves (``keep_leaves`` / ``seeds``): the stored and the
rejected boxes of a search without contractor cover its domain, and their masks hold the values
of elementary tests, which do not depend on how the tests are combined. OMNE's q + 1 search
(``cases.omne``) starts from the q search's leaves, so a box is never tested twice for a
component it has decided (proof in docs/sivia.md, "OMNE from the previous q's leaves").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import bisect
from hilloc.intervals.inclusion import Context, InclusionTest

_MAX_DEPTH = 62


@dataclass(frozen=True)
class Leaves:
    """Boxes (n, d) with their mask rows (n, width) and heap ids (n,): a search's leaves, or its seeds.

    ``layout`` names the leaf tests behind the mask columns (``InclusionTest.mask_layout``), so
    that masks are never read by a test made of other leaves.
    """

    lo: np.ndarray
    hi: np.ndarray
    mask: np.ndarray
    ids: np.ndarray
    layout: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class Paving:
    """Outer and inner approximations of S = {p in [p0] | t(p) = 1} as lists of boxes (n, d)."""

    outer_lo: np.ndarray
    outer_hi: np.ndarray
    inner_lo: np.ndarray
    inner_hi: np.ndarray
    evaluations: dict[str, int] = field(default_factory=dict)
    tested_boxes: int = 0
    leaves: Leaves | None = None  # with keep_leaves: every stored and rejected box, before the merge

    @property
    def is_empty(self) -> bool:
        return len(self.outer_lo) == 0

    @property
    def volume_outer(self) -> float:
        return float(np.prod(self.outer_hi - self.outer_lo, axis=1).sum())

    @property
    def volume_inner(self) -> float:
        return float(np.prod(self.inner_hi - self.inner_lo, axis=1).sum())

    def contains(self, point: np.ndarray) -> bool:
        """Whether a point lies in a box of the outer approximation (float comparisons are exact)."""
        p = np.asarray(point, dtype=float)
        return bool(np.any(np.all((self.outer_lo <= p) & (p <= self.outer_hi), axis=1)))

    def hull(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.is_empty:
            return None
        return self.outer_lo.min(axis=0), self.outer_hi.max(axis=0)

    def components(self, periods: dict[int, float] | None = None) -> int:
        """Connected components of the outer boxes (closed boxes touching are connected).

        ``periods`` maps a dimension to its period (e.g. {2: 2 pi} for a heading), so that boxes
        at both ends of the domain in that dimension touch.
        """
        return connected_components(self.outer_lo, self.outer_hi, periods or {})[0]


def pave(
    domain_lo: np.ndarray,
    domain_hi: np.ndarray,
    test: InclusionTest,
    eps: float,
    contractor=None,
    masked: bool = True,
    merge: bool = True,
    chunk: int = 16384,
    bisect_scale: np.ndarray | None = None,
    seeds: Leaves | None = None,
    keep_leaves: bool = False,
) -> Paving:
    """MASKSIVIA (Table 3) over the box [domain_lo, domain_hi] to precision ``eps``.

    ``test`` must have width 1. ``masked=False`` re-evaluates every elementary test on every box
    (plain SIVIA, for Table 4's comparison). Boxes narrower than eps in every dimension are not
    bisected further (CLASSIFY's w([p]) < eps). A box is bisected across its widest dimension,
    widths multiplied by ``bisect_scale`` if given (e.g. to weigh radians against metres).

    ``seeds``: start from these boxes (which must cover the domain) and their masks instead of
    the domain; the masks must come from a test with the same leaves (``mask_layout``). Each seed
    is first classified from its mask alone (no evaluation): 0 drops it, 1 stores it as inner.
    ``keep_leaves``: return every stored and rejected box with its mask (``Paving.leaves``), the
    seeds of a later search; not with a contractor (what it removes is no leaf).
    """
    if test.width != 1:
        raise ValueError(f"pave needs a test of width 1, got {test.width}: reduce it with all_of or qrelaxed")
    if not eps > 0:
        raise ValueError(f"eps must be positive, got {eps}")
    if keep_leaves and contractor is not None:
        raise ValueError("keep_leaves needs a search without contractor (contracted parts are no leaves)")
    lo0 = np.asarray(domain_lo, dtype=float)[None, :]
    hi0 = np.asarray(domain_hi, dtype=float)[None, :]
    offsets, width = test.mask_layout()
    stored: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    kept: list[Leaves] = []
    if seeds is None:
        stack = [(lo0, hi0, np.full((1, width), b.UNKNOWN), np.ones(1, dtype=np.int64))]
    else:
        if seeds.mask.shape[1] != width or seeds.layout != _layout_key(offsets):
            raise ValueError(f"seeds carry masks of other leaf tests (width {seeds.mask.shape[1]}; the test's: "
                             f"{width}): seeds must come from a test built on the same leaves")  # fmt: skip
        ctx = Context(seeds.lo, seeds.hi, seeds.mask.copy(), offsets, mask_only=True)
        value = test.evaluate_in(ctx, np.ones((len(seeds.lo), 1), dtype=bool))[:, 0]
        true, false, rest = value == b.TRUE, value == b.FALSE, value == b.UNKNOWN
        stored.append((seeds.lo[true], seeds.hi[true], seeds.ids[true], np.ones(np.count_nonzero(true), bool)))
        if keep_leaves:
            kept += [Leaves(seeds.lo[true], seeds.hi[true], ctx.mask[true], seeds.ids[true]),
                     Leaves(seeds.lo[false], seeds.hi[false], ctx.mask[false], seeds.ids[false])]  # fmt: skip
        stack = [(seeds.lo[rest], seeds.hi[rest], ctx.mask[rest], seeds.ids[rest])]
    evaluations: dict[str, int] = {}
    tested = 0
    while stack:
        lo, hi, mask, ids = stack.pop()
        if not len(lo):
            continue
        if len(lo) > chunk:
            stack.append((lo[chunk:], hi[chunk:], mask[chunk:], ids[chunk:]))
            lo, hi, mask, ids = lo[:chunk], hi[:chunk], mask[:chunk], ids[:chunk]
        if contractor is not None:
            lo, hi = contractor.contract(lo, hi)
            alive = np.all(lo <= hi, axis=1)
            lo, hi, mask, ids = lo[alive], hi[alive], mask[alive], ids[alive]
            if not len(lo):
                continue
        if not masked:
            mask = np.full_like(mask, b.UNKNOWN)
        ctx = Context(lo, hi, mask, offsets)
        value = test.evaluate_in(ctx, np.ones((len(lo), 1), dtype=bool))[:, 0]
        tested += len(lo)
        for name, count in ctx.evaluations.items():
            evaluations[name] = evaluations.get(name, 0) + count
        small = np.all(hi - lo < eps, axis=1)
        keep = (value == b.TRUE) | ((value == b.UNKNOWN) & small)
        if np.any(keep):
            stored.append((lo[keep], hi[keep], ids[keep], value[keep] == b.TRUE))
        if keep_leaves:
            leaf = keep | (value == b.FALSE)
            kept.append(Leaves(lo[leaf], hi[leaf], mask[leaf], ids[leaf]))
        split = (value == b.UNKNOWN) & ~small
        if np.any(split):
            if np.any(ids[split] >= 1 << _MAX_DEPTH):
                raise ValueError(f"eps = {eps} needs more than {_MAX_DEPTH} bisections")
            lo_l, hi_l, lo_r, hi_r = bisect(lo[split], hi[split], bisect_scale)
            m = mask[split]
            stack.append((np.concatenate((lo_l, lo_r)), np.concatenate((hi_l, hi_r)), np.concatenate((m, m)),
                          np.concatenate((2 * ids[split], 2 * ids[split] + 1))))  # fmt: skip
    d = lo0.shape[1]
    if stored:
        s_lo, s_hi, s_ids, s_inner = (np.concatenate(parts) for parts in zip(*stored, strict=True))
    else:
        s_lo, s_hi, s_ids, s_inner = np.empty((0, d)), np.empty((0, d)), np.empty(0, np.int64), np.empty(0, bool)
    outer = (s_lo, s_hi)
    inner = (s_lo[s_inner], s_hi[s_inner])
    if merge:
        outer = merge_siblings(s_lo, s_hi, s_ids)
        inner = merge_siblings(s_lo[s_inner], s_hi[s_inner], s_ids[s_inner])
    leaves = None
    if keep_leaves:
        empty = Leaves(np.empty((0, d)), np.empty((0, d)), np.empty((0, width), np.uint8), np.empty(0, np.int64))
        parts = kept or [empty]
        arrays = (np.concatenate(p) for p in zip(*((x.lo, x.hi, x.mask, x.ids) for x in parts), strict=True))
        leaves = Leaves(*arrays, layout=_layout_key(offsets))
    return Paving(outer[0], outer[1], inner[0], inner[1], evaluations, tested, leaves)


def _layout_key(offsets: dict[int, int]) -> tuple[tuple[int, int], ...]:
    return tuple(sorted(offsets.items(), key=lambda item: item[1]))


def merge_siblings(lo: np.ndarray, hi: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Table 2's merge: two stored children of one parent become the parent, as long as possible.

    Children are merged only when their union is exactly a box (always so without a contractor);
    the merged box is then that union, so the set covered does not change.
    """
    lo, hi, ids = lo.copy(), hi.copy(), ids.copy()
    while len(ids) > 1:
        order = np.argsort(ids, kind="stable")
        lo, hi, ids = lo[order], hi[order], ids[order]
        left = np.nonzero((ids[:-1] % 2 == 0) & (ids[1:] == ids[:-1] + 1))[0]
        if not len(left):
            break
        right = left + 1
        same = (lo[left] == lo[right]) & (hi[left] == hi[right])
        touching = (lo[left] <= hi[right]) & (lo[right] <= hi[left])
        exact_union = (np.count_nonzero(~same, axis=1) <= 1) & np.all(same | touching, axis=1)
        left, right = left[exact_union], right[exact_union]
        if not len(left):
            break
        lo[left] = np.minimum(lo[left], lo[right])
        hi[left] = np.maximum(hi[left], hi[right])
        ids[left] //= 2
        keep = np.ones(len(ids), dtype=bool)
        keep[right] = False
        lo, hi, ids = lo[keep], hi[keep], ids[keep]
    return lo, hi


def connected_components(lo: np.ndarray, hi: np.ndarray, periods: dict[int, float]) -> tuple[int, np.ndarray]:
    """Number of connected components of a union of closed boxes, and each box's component label."""
    n = len(lo)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    shifts = [np.zeros(lo.shape[1])]
    for dim, period in periods.items():
        for sign in (-1.0, 1.0):
            s = np.zeros(lo.shape[1])
            s[dim] = sign * period
            shifts.append(s)
    block = 1024
    for start in range(0, n, block):
        a_lo, a_hi = lo[start : start + block, None, :], hi[start : start + block, None, :]
        touch = np.zeros((len(a_lo), n), dtype=bool)
        for s in shifts:
            touch |= np.all((a_lo + s <= hi[None, :, :]) & (lo[None, :, :] <= a_hi + s), axis=2)
        for i, j in zip(*np.nonzero(touch), strict=True):
            ri, rj = find(start + i), find(j)
            if ri != rj:
                parent[ri] = rj
    labels = np.array([find(i) for i in range(n)])
    return len(np.unique(labels)), labels
