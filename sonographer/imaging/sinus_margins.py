"""Randomized kidneys by how far their standard plane lies inside the renal sinus's edge.

:attr:`~sonographer.imaging.phantoms.KidneyPhantom.sinus_margin_m`: a probe moved more than the margin
across the standard plane (away from the hilum) shows no sinus, and near the plane the sinus is the
structure that changes within a millimetre.  Kidneys with a small margin are the hard examples for a
reward that must tell the standard plane from a plane just beside it.
"""

from __future__ import annotations

from typing import Mapping

from sonographer.errors import SonographerError


def sinus_margins_mm(first: int, last: int) -> dict[int, float]:
    """{K: sinus margin of ``kidney_random_<K>`` in mm} for first <= K <= last."""
    from sonographer.imaging.random_phantoms import build_random_phantom, random_phantom_name

    if first < 0 or last < first:
        raise SonographerError(f"need 0 <= first <= last seed, got {first}, {last}")
    return {k: build_random_phantom(random_phantom_name("kidney", k)).sinus_margin_m * 1e3
            for k in range(first, last + 1)}


def select_small_margins(margins_mm: Mapping[int, float], max_mm: float, count: int) -> list[int]:
    """The first ``count`` seeds (in increasing order) whose margin (mm) is at most ``max_mm``;
    SonographerError if fewer exist."""
    if count < 1:
        raise SonographerError(f"count must be >= 1, got {count}")
    chosen = [k for k in sorted(margins_mm) if margins_mm[k] <= max_mm][:count]
    if len(chosen) < count:
        span = f"{min(margins_mm)}..{max(margins_mm)}" if margins_mm else "the range"
        raise SonographerError(f"only {len(chosen)} seeds in {span} have a sinus margin <= {max_mm:g} mm; "
                               "widen --first/--last or raise --max-mm")
    return chosen
