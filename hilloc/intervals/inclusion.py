"""Composable inclusion tests over batches of boxes (Kieffer et al. 2000, Sec. 4-5).

An inclusion test maps each box of a batch to a Boolean interval (eq. 15). Elementary tests are
``Leaf`` families (``width`` components, e.g. dat_i for every sensor i); combinations are built
with ``&``, ``|``, ``~``, ``strengthen`` (Theorem 1), ``all_of`` and ``qrelaxed`` (eq. 14), the way
codac composes separators. Evaluation is lazy, left to right (the Remark of Sec. 4.3): the right
operand of ``&`` is evaluated only on boxes the left one did not reject, and ``strengthen(t, u)``
evaluates u first and t only where u did not reject.

Masks (Sec. 5.1, eq. 25): every leaf component's value on a box is kept in a mask row that the
box's children inherit; a component already decided (0 or 1) is never evaluated again, since it
holds on every sub-box.
"""

from __future__ import annotations

import numpy as np

from hilloc.intervals import boolean as b


class Context:
    """One batch of boxes being tested, with its mask rows (one column per leaf component).

    With ``mask_only`` no leaf is evaluated: each reads its mask (UNKNOWN where undecided), which
    is still an inclusion test (a component's value replaced by [0, 1] only widens the result).
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, mask: np.ndarray, offsets: dict[int, int],
                 mask_only: bool = False) -> None:  # fmt: skip
        self.lo, self.hi, self.mask, self.offsets, self.mask_only = lo, hi, mask, offsets, mask_only
        self.evaluations: dict[str, int] = {}

    def block(self, leaf: Leaf) -> np.ndarray:
        start = self.offsets[id(leaf)]
        return self.mask[:, start : start + leaf.width]


class InclusionTest:
    """Base of all tests: ``width`` Boolean-interval components per box."""

    width: int = 1

    def leaves(self) -> list[Leaf]:
        raise NotImplementedError

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        """Values (n, width); entries where ``want`` is false may be left UNKNOWN."""
        raise NotImplementedError

    def mask_layout(self) -> tuple[dict[int, int], int]:
        """Column offset of each distinct leaf in a mask row, and the row length."""
        offsets: dict[int, int] = {}
        total = 0
        for leaf in self.leaves():
            if id(leaf) not in offsets:
                offsets[id(leaf)] = total
                total += leaf.width
        return offsets, total

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Evaluate on boxes (n, d) without a prior mask; returns (n, width)."""
        offsets, total = self.mask_layout()
        ctx = Context(np.asarray(lo, float), np.asarray(hi, float), np.full((len(lo), total), b.UNKNOWN), offsets)
        return self.evaluate_in(ctx, np.ones((len(lo), self.width), dtype=bool))

    def __and__(self, other: InclusionTest) -> InclusionTest:
        return _Binary(self, other, "and")

    def __or__(self, other: InclusionTest) -> InclusionTest:
        return _Binary(self, other, "or")

    def __invert__(self) -> InclusionTest:
        return _Not(self)


class Leaf(InclusionTest):
    """An elementary test family; subclasses implement ``evaluate`` on (box, component) pairs."""

    def __init__(self, width: int, name: str) -> None:
        self.width, self.name = width, name

    def evaluate(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Boolean intervals of component ``cols[k]`` on box ``rows[k]`` (uint8 array like rows)."""
        raise NotImplementedError

    def leaves(self) -> list[Leaf]:
        return [self]

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        block = ctx.block(self)
        if ctx.mask_only:
            return block
        rows, cols = np.nonzero(want & (block == b.UNKNOWN))
        if len(rows):
            block[rows, cols] = self.evaluate(ctx.lo, ctx.hi, rows, cols)
            ctx.evaluations[self.name] = ctx.evaluations.get(self.name, 0) + len(rows)
        return block


def _fit(want: np.ndarray, width: int) -> np.ndarray:
    if want.shape[1] == width:
        return want
    if width == 1:
        return want.any(axis=1, keepdims=True)
    return np.broadcast_to(want, (len(want), width))


class _Binary(InclusionTest):
    def __init__(self, left: InclusionTest, right: InclusionTest, op: str) -> None:
        if left.width != right.width and 1 not in (left.width, right.width):
            raise ValueError(f"cannot combine tests of widths {left.width} and {right.width}")
        self.left, self.right, self.op = left, right, op
        self.width = max(left.width, right.width)

    def leaves(self) -> list[Leaf]:
        return self.left.leaves() + self.right.leaves()

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        va = self.left.evaluate_in(ctx, _fit(want, self.left.width))
        settled = b.FALSE if self.op == "and" else b.TRUE
        still = np.broadcast_to(want, (len(want), self.width)) & np.broadcast_to(va != settled, (len(want), self.width))
        vb = self.right.evaluate_in(ctx, _fit(still, self.right.width))
        combine = b.logical_and if self.op == "and" else b.logical_or
        return combine(va, vb)


class _Not(InclusionTest):
    def __init__(self, inner: InclusionTest) -> None:
        self.inner, self.width = inner, inner.width

    def leaves(self) -> list[Leaf]:
        return self.inner.leaves()

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        return b.logical_not(self.inner.evaluate_in(ctx, want))


class _Strengthen(InclusionTest):
    def __init__(self, test: InclusionTest, necessary: InclusionTest) -> None:
        if test.width != necessary.width:
            raise ValueError(f"strengthen needs equal widths, got {test.width} and {necessary.width}")
        self.test, self.necessary, self.width = test, necessary, test.width

    def leaves(self) -> list[Leaf]:
        return self.necessary.leaves() + self.test.leaves()

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        vu = self.necessary.evaluate_in(ctx, want)
        vt = self.test.evaluate_in(ctx, want & (vu != b.FALSE))
        return b.strengthen(vt, vu)


class _Reduce(InclusionTest):
    """q-relaxed AND of a family's components, evaluated group by group: a box is dropped from the
    later groups as soon as more than q of its components are false (the batch counterpart of a
    short-circuit AND). Groups interleave the components (0, g, 2g, ...), so each group sees the
    whole family (for a sensor belt: all directions)."""

    def __init__(self, inner: InclusionTest, q: int, groups: int = 4) -> None:
        if q < 0:
            raise ValueError(f"q must be >= 0, got {q}")
        self.inner, self.q, self.width = inner, q, 1
        self.groups = max(1, min(groups, inner.width))

    def leaves(self) -> list[Leaf]:
        return self.inner.leaves()

    def evaluate_in(self, ctx: Context, want: np.ndarray) -> np.ndarray:
        k = self.inner.width
        alive = want[:, 0].copy()
        values = np.full((len(want), k), b.UNKNOWN)
        for g in range(self.groups):
            cols = np.zeros(k, dtype=bool)
            cols[g :: self.groups] = True
            group_want = alive[:, None] & cols[None, :]
            v = self.inner.evaluate_in(ctx, group_want)
            values[:, cols] = v[:, cols]
            alive &= np.count_nonzero(values == b.FALSE, axis=1) <= self.q
            if not alive.any():
                break
        return b.qrelaxed_and(values, self.q, axis=1)[:, None]


def strengthen(test: InclusionTest, necessary: InclusionTest) -> InclusionTest:
    """Theorem 1: ([0, 1] AND necessary) INTERSECT test, where test implies necessary (e.g. Prop. 1)."""
    return _Strengthen(test, necessary)


def all_of(test: InclusionTest) -> InclusionTest:
    """AND of a family's components."""
    return _Reduce(test, 0)


def qrelaxed(test: InclusionTest, q: int) -> InclusionTest:
    """The q-relaxed AND of a family's components (eq. 14): all but at most q hold."""
    return _Reduce(test, q)
