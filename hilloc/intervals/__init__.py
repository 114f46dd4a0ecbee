"""Interval analysis for guaranteed global localization (Kieffer, Jaulin, Walter, Meizel 2000).

Boolean intervals (``boolean``), outward-rounded interval arrays (``boxes``), composable inclusion
tests (``inclusion``) and contractors (``contractors``), the batch masked SIVIA paver (``paver``),
the room-map tests of the paper (``room``), the landmark problem (``landmarks``) and the paper's
test cases (``cases``). All pure: no I/O, no clocks except where a case reports its own run time.
"""
