"""Scan paths, the coarse planner over virtual slices, fine-search strategies and navigation metrics."""
