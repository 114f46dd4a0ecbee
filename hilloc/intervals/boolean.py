"""Boolean intervals and three-valued logic (Kieffer et al. 2000, Sec. 4.1, Table 1, eq. 14).

A Boolean interval is one of 0 (false), 1 (true) or [0, 1] (indeterminate). It is stored as a
two-bit set of the values it may take: bit 0 = "may be false", bit 1 = "may be true", so
FALSE = 0b01, TRUE = 0b10, UNKNOWN = 0b11. With that encoding the set intersection of
Theorem 1 is a bitwise AND, and the logical operators of Table 1 are bit formulas that work
elementwise on ``uint8`` numpy arrays as well as on single values.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

_MAY_BE_FALSE = 0b01
_MAY_BE_TRUE = 0b10


class BoolInterval(IntEnum):
    """An element of IB = {0, 1, [0, 1]} (the integer value is its bit set)."""

    FALSE = _MAY_BE_FALSE
    TRUE = _MAY_BE_TRUE
    UNKNOWN = _MAY_BE_FALSE | _MAY_BE_TRUE

    def __and__(self, other: object) -> BoolInterval:
        return BoolInterval(int(logical_and(np.uint8(self), np.uint8(other))))

    def __or__(self, other: object) -> BoolInterval:
        return BoolInterval(int(logical_or(np.uint8(self), np.uint8(other))))

    def __invert__(self) -> BoolInterval:
        return BoolInterval(int(logical_not(np.uint8(self))))


FALSE, TRUE, UNKNOWN = (np.uint8(v) for v in (BoolInterval.FALSE, BoolInterval.TRUE, BoolInterval.UNKNOWN))


def from_bounds(surely: np.ndarray, possibly: np.ndarray) -> np.ndarray:
    """The Boolean interval of a test that holds surely where ``surely`` and possibly where ``possibly``.

    ``surely`` must imply ``possibly``; where ``possibly`` is false the result is FALSE.
    """
    surely = np.asarray(surely, dtype=bool)
    possibly = np.asarray(possibly, dtype=bool)
    may_true = possibly.astype(np.uint8) << 1
    may_false = (~surely).astype(np.uint8)
    return may_true | may_false


def logical_and(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Table 1's AND: may be true iff both may be; may be false iff either may be."""
    return (a & b & _MAY_BE_TRUE) | ((a | b) & _MAY_BE_FALSE)


def logical_or(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Table 1's OR: may be true iff either may be; may be false iff both may be."""
    return ((a | b) & _MAY_BE_TRUE) | (a & b & _MAY_BE_FALSE)


def logical_not(a: np.ndarray) -> np.ndarray:
    """Negation swaps the two bits."""
    return ((a & _MAY_BE_TRUE) >> 1) | ((a & _MAY_BE_FALSE) << 1)


def strengthen(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Theorem 1: ([0, 1] AND u) INTERSECT t, for tests where t implies u.

    Where u is FALSE so is the result; elsewhere it is t. (The intersection is never empty when
    both are inclusion tests, because u FALSE forces every point of the box to fail t.)
    """
    return np.where(u == FALSE, FALSE, t).astype(np.uint8)


def all_of(values: np.ndarray, axis: int = -1) -> np.ndarray:
    """AND over an axis (the q = 0 case of ``qrelaxed_and``)."""
    return qrelaxed_and(values, 0, axis=axis)


def any_of(values: np.ndarray, axis: int = -1) -> np.ndarray:
    """OR over an axis."""
    values = np.asarray(values, dtype=np.uint8)
    may_true = np.bitwise_or.reduce(values & _MAY_BE_TRUE, axis=axis)
    may_false = np.bitwise_and.reduce(values & _MAY_BE_FALSE, axis=axis)
    return (may_true | may_false).astype(np.uint8)


def qrelaxed_and(values: np.ndarray, q: int, axis: int = -1) -> np.ndarray:
    """The q-relaxed AND of eq. (14): true iff at least m - q of the m tests are true.

    Its interval counterpart sums the interval values (Sec. 4.1, second example): the sum lies in
    [number surely true, number possibly true], compared with m - q.
    """
    values = np.asarray(values, dtype=np.uint8)
    m = values.shape[axis]
    if q < 0:
        raise ValueError(f"q must be >= 0, got {q}")
    need = m - q
    surely = np.count_nonzero(values == TRUE, axis=axis)
    possibly = np.count_nonzero(values & _MAY_BE_TRUE, axis=axis)
    return from_bounds(surely >= need, possibly >= need)


def chi(t: np.ndarray, y_lo, y_hi, z_lo, z_hi) -> tuple[np.ndarray, np.ndarray]:
    """Kearfott's chi, interval counterpart eq. (19): [y] if t, [z] if not t, their hull if unknown."""
    lo = np.where(t == TRUE, y_lo, np.where(t == FALSE, z_lo, np.minimum(y_lo, z_lo)))
    hi = np.where(t == TRUE, y_hi, np.where(t == FALSE, z_hi, np.maximum(y_hi, z_hi)))
    return lo, hi
