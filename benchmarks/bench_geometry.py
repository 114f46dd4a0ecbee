"""Polygon operations: hilloc's pure-Python convex kernels against shapely (GEOS) and numpy.

    python benchmarks/bench_geometry.py

Sizes are those of the lab localizer: a marker set of ~16 vertices against a sensor sector
of ~8. Prints the median time per operation and the ratio to hilloc's own, all measured in
this process. shapely is timed twice: with the construction of its geometries from vertex
arrays (what the localizer would pay, its sets being new every step) and on prebuilt ones.
"""

from __future__ import annotations

import math
import timeit

import numpy as np
import shapely

from hilloc.geometry import Arc, ConvexPolygon


def median_us(func, repeat: int = 7, number: int = 2000) -> float:
    return float(np.median(timeit.repeat(func, repeat=repeat, number=number))) / number * 1e6


def main() -> None:
    marker = ConvexPolygon.disk((0.15, -0.65), 0.05, 16)
    sector = ConvexPolygon.annular_sector((0.191, 0.069), 0.65, 0.80, Arc.around(-1.45, math.radians(9)))
    sensor_box = ConvexPolygon.box(0.18, 0.059, 0.20, 0.079)
    mv, sv, bv = marker.vertices, sector.vertices, sensor_box.vertices
    sm, ss = shapely.Polygon(mv), shapely.Polygon(sv)

    rows = []
    ours = median_us(lambda: marker & sector)
    rows.append(
        (
            "intersection 16 x 8",
            ours,
            [
                (
                    "shapely incl. construction",
                    median_us(lambda: shapely.get_coordinates(shapely.Polygon(mv).intersection(shapely.Polygon(sv)))),
                ),
                ("shapely prebuilt", median_us(lambda: sm.intersection(ss))),
            ],
        )
    )
    ours = median_us(lambda: sensor_box + sector)
    rows.append(
        (
            "Minkowski sum 4 + 8",
            ours,
            [
                (
                    "numpy pairwise sums + hull",
                    median_us(lambda: ConvexPolygon.hull((bv[:, None, :] + sv[None, :, :]).reshape(-1, 2))),
                ),
                (
                    "shapely hull of pairwise sums",
                    median_us(lambda: shapely.MultiPoint((bv[:, None, :] + sv[None, :, :]).reshape(-1, 2)).convex_hull),
                ),
            ],
        )
    )
    ours = median_us(lambda: marker.area)
    rows.append(("area (cached after first use)", ours, [("shapely prebuilt", median_us(lambda: sm.area))]))
    pts = np.random.default_rng(0).normal((0.15, -0.65), 0.05, (1000, 2))
    ours = median_us(lambda: marker.contains_points(pts), number=200)
    rows.append(
        (
            "1000 point tests (numpy)",
            ours,
            [
                ("shapely.contains_xy", median_us(lambda: shapely.contains_xy(sm, pts[:, 0], pts[:, 1]), number=200)),
            ],
        )
    )
    for name, t, others in rows:
        print(f"{name:<32} hilloc {t:8.1f} us")
        for other, u in others:
            print(f"    {other:<34} {u:8.1f} us   x{u / t:5.2f} of hilloc")


if __name__ == "__main__":
    main()
