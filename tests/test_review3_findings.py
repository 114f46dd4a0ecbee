"""Counterexamples from the third adversarial review: the compiled geometry kernels (commit 4b67a1a).

Each test is one concrete, deterministic input. Bits are compared as raw float64 bytes (signed
zeros included); containment is decided exactly (fractions.Fraction on the float vertices,
``exact_oracle``). Each test fails on the code under review.
"""

import os
import struct
import subprocess
import sys
from pathlib import Path

from hilloc.geometry import ConvexPolygon
from hilloc.geometry import _kernels as k
from hilloc.geometry.polygon import use_kernels

import exact_oracle as exact


def bits(points) -> list[bytes]:
    return [struct.pack("<dd", float(x), float(y)) for x, y in points]


# A 9-vertex sliver: a strictly convex chain of 8 vertices lying ~tol (5.3e-12) outside the
# first edge of a triangle and nearly parallel to it, plus an apex 1e-3 m inside.
SLIVER = [
    (-0.13035488073500157, -0.4261429216049417),
    (-0.13033957712932007, -0.4261337958166715),
    (-0.13026305910091276, -0.4260881668753204),
    (-0.13021714828386835, -0.42606078951050974),
    (-0.1300488086213722, -0.42596040583953726),
    (-0.1296662184793356, -0.4257322611327815),
    (-0.12948257521115805, -0.4256227516735387),
    (-0.12934484276002492, -0.42554061957910655),
    (-0.13035437737499508, -0.42497832206911385),
]
TRIANGLE = [
    (-2.483671545730205, -1.8294638163315722),
    (2.223987125835418, 0.9777894009449207),
    (-1.1541770705899785, 1.2919340498526501),
]


def test_clip_kernel_overruns_its_kept_array_and_drops_a_vertex_inside_both_sets():
    """``_kernels._clip`` sizes ``kept`` as m + 2 rows, but the float distances of a chain of
    vertices lying within rounding of -tol alternate in/out of the band: here m = 9, 6 vertices
    are kept and there are 6 crossings, so 12 rows are written into an 11-row array (with
    NUMBA_BOUNDSCHECK=1 the kernel raises IndexError: index is out of bounds). Without bounds
    checks the 12th row (the apex, a vertex of the sliver strictly inside the triangle) is
    written past the end and lost; ``kept[:n]`` keeps 11 rows; the kernel returns DONE with 8
    vertices where the reference returns 9, and the result misses the apex and every vertex of
    the exact intersection: an inner result (soundness), through the public ``&``."""
    p, q = ConvexPolygon(SLIVER), ConvexPolygon(TRIANGLE)
    apex = SLIVER[-1]
    assert exact.contains(p, apex) and exact.contains(q, apex)  # the apex is in P & Q, exactly
    with use_kernels(False):
        reference = p & q
    assert exact.contains_all(reference, exact.intersection_vertices(p, q))  # the reference is outer
    status, _ = k.intersection(p._coords(), q._coords())
    assert status == k.DONE
    got = p & q
    assert exact.contains(got, apex), "the kernel's intersection misses a point of P & Q"
    assert bits(got.points) == bits(reference.points)


def test_clip_kernel_overrun_corrupts_the_heap_and_aborts_the_process():
    """The same overrun at 115 vertices (``tests/data/review3_clip_overflow.json``): 105 of the
    sliver's vertices are kept and 20 crossings found, 125 rows written into a 117-row array.
    The writes past the end corrupt the heap: the process dies with glibc's ``malloc():
    invalid size (unsorted)`` (SIGABRT), not an exception the live loop could report. Run in a
    child process so that the suite survives; the child must exit 0 with the reference's bits."""
    script = (
        "import json, struct, sys\n"
        "from hilloc.geometry import ConvexPolygon\n"
        "from hilloc.geometry.polygon import use_kernels\n"
        "case = json.load(open(sys.argv[1]))['heap_abort']\n"
        "p = ConvexPolygon(case['subject']); q = ConvexPolygon(case['clipper'])\n"
        "with use_kernels(False):\n"
        "    want = (p & q).points\n"
        "got = (p & q).points\n"
        "pack = lambda pts: [struct.pack('<dd', x, y) for x, y in pts]\n"
        "sys.exit(0 if pack(got) == pack(want) else 3)\n"
    )
    data = Path(__file__).parent / "data" / "review3_clip_overflow.json"
    done = subprocess.run([sys.executable, "-c", script, str(data)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"child exited {done.returncode}: {done.stderr.strip()[-200:]}"


def test_clip_no_longer_cuts_when_an_edge_vector_squared_overflows():
    """The commit replaced ``math.hypot(ex, ey)`` by ``math.sqrt(ex * ex + ey * ey)`` in the
    reference ``_clip`` and ``_outward_crossing`` (to match the kernel). For edges longer than
    ~1.3e154 the square overflows, the length is inf and the clipping normal (0, 0): every
    distance is 0, no half-plane cuts, and the intersection of two disjoint triangles at 1e160
    comes back as the whole subject instead of empty (it was empty before the commit). Outer,
    so not unsound, but an emptied set (an assumption violation to report) is no longer seen,
    and docs/soundness.md rule 3 ("its error is below 1e-14 of the coordinates' scale") is false
    there. The kernels give up at 2^450, so this is the reference's behaviour with and without
    them."""
    s = 1e160
    # Fixed twice: edge lengths are scaled where the squares overflow (so such edges cut), and
    # since review 4 sets beyond 1e150 m are outside hilloc's domain: refused when made, and
    # intersected outer (an operand) when made internally.
    try:
        ConvexPolygon([(0.0, 0.0), (s, 0.0), (0.0, s)])
    except ValueError as e:
        assert "1e+150 m" in str(e)
    else:
        raise AssertionError("a triangle at 1e160 was made")
    p = ConvexPolygon._wrap(((0.0, 0.0), (s, 0.0), (0.0, s)))
    q = ConvexPolygon._wrap(((0.6 * s, 0.6 * s), (s, 0.6 * s), (0.6 * s, s)))
    assert exact.intersection_vertices(p, q) == []  # disjoint, exactly
    with use_kernels(False):
        assert (p & q).is_empty or (p & q) is p or (p & q) is q
    # the scaled length at the magnitudes it is for: an edge of 1e149 cuts
    t = 1e149
    a = ConvexPolygon([(0.0, 0.0), (t, 0.0), (0.0, t)])
    b = ConvexPolygon([(0.6 * t, 0.6 * t), (t, 0.6 * t), (0.6 * t, t)])
    for kernels in (True, False):
        with use_kernels(kernels):
            assert (a & b).is_empty


def test_vertices_of_an_intersection_alias_another_polygons_kernel_array():
    """When no edge cuts, ``_kernels.intersection`` returns its subject array itself and
    ``_wrap_xy`` wraps it: ``small & box`` shares ``small``'s ``_xy``, and ``vertices`` is now a
    read-only *view* of that writable array (before, each polygon's ``vertices`` was its own
    copy). numpy lets a view of a writable base be made writable again, so writing through
    the intersection's ``vertices`` silently moves ``small`` for the kernels while
    ``small.points`` (and so the reference) still shows the old vertices."""
    small = ConvexPolygon.disk((0.0, 0.0), 1.0, 16)
    box = ConvexPolygon.box(-5.0, -5.0, 5.0, 5.0)
    with use_kernels(False):
        want = (small + box).bounds
    v = (small & box).vertices
    v.setflags(write=True)
    v *= 10.0
    assert (small + box).bounds == want, "another polygon's vertex array moved small"


def test_cached_kernels_keep_stale_predicate_constants(tmp_path):
    """``@njit(cache=True)`` freezes the module globals it reads (``ORIENT_FILTER``,
    ``CROSS_FILTER``, ``UNDERFLOW_GUARD`` from ``predicates.py``) into the on-disk cache, and
    numba invalidates that cache only when ``_kernels.py`` itself changes. Changing a constant
    in ``predicates.py`` (a fix, a hand mutant, mutation testing in place) leaves the
    kernels, which the localizer runs, on the old value until ``__pycache__`` is cleared: the
    module doc's "the exact predicates are the same too" then silently stops being true."""
    root = Path(__file__).resolve().parents[1] / "hilloc"
    (tmp_path / "hilloc" / "geometry").mkdir(parents=True)
    (tmp_path / "hilloc" / "__init__.py").write_text((root / "__init__.py").read_text())
    for f in (root / "geometry").glob("*.py"):
        (tmp_path / "hilloc" / "geometry" / f.name).write_text(f.read_text())
    probe = (
        "from hilloc.geometry import _kernels as k, predicates as p\n"
        "args = (0.0, 0.0, 1.0, 1.0, 2.0, 2.0)\n"  # exactly collinear: the filter bound decides
        "print(k.orient(*args), p.orient(*args))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> str:
        done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=300)  # fmt: skip
        assert done.returncode == 0, done.stderr[-300:]
        return done.stdout.split()

    assert run() == ["0", "0"]  # compiles and caches
    # Fixed: the constants are defined in _kernels.py (predicates imports them), so changing
    # one where it is defined also invalidates the compiled cache.
    assert "UNDERFLOW_GUARD = 1e-280" not in (tmp_path / "hilloc" / "geometry" / "predicates.py").read_text()
    kernels = tmp_path / "hilloc" / "geometry" / "_kernels.py"
    text = kernels.read_text()
    assert "UNDERFLOW_GUARD = 1e-280" in text
    kernels.write_text(text.replace("UNDERFLOW_GUARD = 1e-280", "UNDERFLOW_GUARD = -1e300"))
    kernel, reference = run()
    assert reference == "1"  # the changed reference sees the change
    assert kernel == reference, "the cached kernel still runs the old UNDERFLOW_GUARD"


def test_soundness_proofs_describe_the_code_the_localizer_runs():
    """docs/soundness.md rule 1 still says the undecided determinants are "computed exactly in
    integers" and rules 2-8 name only the reference functions; since 4b67a1a the localizer
    runs ``hilloc/geometry/_kernels.py`` (Dekker products and Grow-Expansion, giving up outside
    [2^-450, 2^450]), which the document never mentions. ``polygon.py``'s module doc likewise
    still says "the operations run on plain Python floats"."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "soundness.md").read_text()
    assert "_kernels" in text
