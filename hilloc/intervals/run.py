"""``hilloc sivia``: run one of the paper's test cases, print a table, write JSON and .rrd (shell)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from hilloc.intervals.cases import EPS, HEADING_PERIOD, Problem, case, omne
from hilloc.intervals.paver import Paving


@dataclass(frozen=True)
class CaseResult:
    """One case's outcome; ``as_json`` gives the issue's JSON contract."""

    case: int
    eps: float
    q: int
    truth_inside: bool
    boxes_outer: int
    boxes_inner: int
    volume_outer: float
    components: int
    time_s: float

    def as_json(self) -> dict:
        return {
            "case": self.case, "eps": self.eps, "q": self.q, "truth_inside": self.truth_inside,
            "boxes_outer": self.boxes_outer, "boxes_inner": self.boxes_inner, "volume_outer": self.volume_outer,
            "components": self.components, "time_s": self.time_s,
        }  # fmt: skip


def timed_searches(problem: Problem, qs: list[int], eps: float) -> Iterator[tuple[int, Paving, float]]:
    """(q, paving, seconds) for one q, or OMNE's chain over ``qs`` = 0, 1, ... (until nonempty)."""
    start = time.perf_counter()
    if len(qs) == 1:
        yield qs[0], problem.solve(qs[0], eps), time.perf_counter() - start
        return
    for qi, paving in omne(problem, eps, qs[-1]):
        yield qi, paving, time.perf_counter() - start
        start = time.perf_counter()


def _hull_text(paving: Paving) -> str:
    hull = paving.hull()
    if hull is None:
        return "empty"
    return "".join(f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(np.floor(hull[0] * 100) / 100,
                                                             np.ceil(hull[1] * 100) / 100, strict=True))  # fmt: skip


def run_case(number: int, eps: float = EPS, q: int | None = None, json_path: str | None = None,
             rrd_path: str | None = None, out: TextIO | None = None) -> int:  # fmt: skip
    """Solve case ``number``; for case 3 without ``q``, OMNE: q = 0, 1, ... until nonempty.

    Returns 0, or 1 when the truth is outside the outer set although q >= the outliers injected
    (a broken guarantee).
    """
    problem = case(number)
    print(f"case {number}: truth (x, y, theta) = ({problem.truth[0]:g}, {problem.truth[1]:g}, "
          f"{problem.truth[2]:.4f}); {problem.ring.size} sonars, {problem.room.size} map segments, "
          f"eps {eps:g}, in_room {'on' if problem.use_in_room else 'off'}, outliers injected: {problem.outliers}",
          file=out)  # fmt: skip
    print(f"{'q':>3} {'boxes':>7} {'inner':>6} {'volume':>10} {'comp':>5} {'truth in':>9} {'time s':>8} "
          f"{'cum. s':>8}  bounding box (outward rounded)", file=out)  # fmt: skip
    qs = [q] if q is not None else ([0] if number != 3 else list(range(problem.ring.size)))
    total = 0.0
    for qi, paving, seconds in timed_searches(problem, qs, eps):
        total += seconds
        comps = paving.components(HEADING_PERIOD)
        inside = paving.contains(problem.truth)
        print(f"{qi:>3} {len(paving.outer_lo):>7} {len(paving.inner_lo):>6} {paving.volume_outer:>10.3e} "
              f"{comps:>5} {str(inside):>9} {seconds:>8.3f} {total:>8.3f}  {_hull_text(paving)}", file=out)  # fmt: skip
        if not paving.is_empty:
            break
    result = CaseResult(number, eps, qi, inside, len(paving.outer_lo), len(paving.inner_lo), paving.volume_outer,
                        comps, total)  # fmt: skip
    if json_path:
        Path(json_path).write_text(json.dumps(result.as_json(), indent=2) + "\n")
        print(f"wrote {json_path}", file=out)
    if rrd_path:
        from hilloc.intervals.recording import record

        record(Path(rrd_path), problem, paving)
        print(f"recorded {rrd_path} (open with `rerun {rrd_path}`)", file=out)
    broken = not inside and qi >= problem.outliers
    return 1 if broken else 0
