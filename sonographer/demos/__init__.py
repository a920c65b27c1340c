"""Expert demonstrations: a scripted human-like expert, recording as PLUS sequence files, cleaning (eqs. 11-12)."""
