"""Tissue phantoms, the B-mode image model and virtual slicing of volumes (pure numpy)."""
