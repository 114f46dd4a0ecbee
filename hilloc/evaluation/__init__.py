"""Reproductions of the papers' evaluations (Li et al. 2023, Sec. 6)."""
