"""Interval analysis for guaranteed global localization (Kieffer, Jaulin, Walter, Meizel 2000).

Core (pure): Boolean intervals (``boolean``), outward-rounded interval arrays (``boxes``),
composable inclusion tests (``inclusion``) and contractors (``contractors``), the batch masked
SIVIA paver (``paver``), the room-map tests of the paper (``room``), the paper's test cases
(``cases``), the landmark problem (``landmarks``) and onboard-lidar localization (``onboard``).
Shell: ``run`` (``hilloc sivia``), ``locate_run`` (``hilloc locate``), ``recording`` (Rerun).
See docs/sivia.md.
"""
