"""Sound 2-D set geometry: intervals, arcs and convex polygons, every operation outer."""

from hilloc.geometry.arc import FULL_CIRCLE, Arc, hull_of_arcs, wrap
from hilloc.geometry.interval import Interval
from hilloc.geometry.polygon import GUARD, ConvexPolygon, bearing_range, hull_of, use_kernels, warm_up

__all__ = [
    "FULL_CIRCLE",
    "GUARD",
    "Arc",
    "ConvexPolygon",
    "Interval",
    "bearing_range",
    "hull_of",
    "hull_of_arcs",
    "use_kernels",
    "warm_up",
    "wrap",
]
