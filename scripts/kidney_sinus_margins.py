"""How far each randomized kidney's standard plane lies inside its renal sinus's edge, and the hard-example
selection of the sixteenth session's protocol.

``KidneyPhantom.sinus_margin_m``: a probe moved more than the margin across the standard plane (away from
the hilum) shows no sinus, and near the plane the sinus is the only structure that changes within a
millimetre (docs/reward.md, "Fourteenth session").  Lists ``kidney_random_<K>`` for K in a range with its
margin and picks the first ``--count`` seeds at or below ``--max-mm``.  Usage::

    python scripts/kidney_sinus_margins.py --first 50 --last 120 --max-mm 0.6 --count 6 --report margins.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sonographer.errors import SonographerError
from sonographer.imaging.random_phantoms import build_random_phantom, random_phantom_name


def sinus_margins_mm(first: int, last: int) -> dict[int, float]:
    """{K: sinus margin of ``kidney_random_<K>`` in mm} for first <= K <= last."""
    return {k: build_random_phantom(random_phantom_name("kidney", k)).sinus_margin_m * 1e3
            for k in range(first, last + 1)}


def select_small_margins(margins_mm: dict[int, float], max_mm: float, count: int) -> list[int]:
    """The first ``count`` seeds (in increasing order) whose margin is at most ``max_mm``; ValueError if
    fewer exist in the range."""
    chosen = [k for k in sorted(margins_mm) if margins_mm[k] <= max_mm][:count]
    if len(chosen) < count:
        raise ValueError(f"only {len(chosen)} seeds in {min(margins_mm)}..{max(margins_mm)} have a sinus margin "
                         f"<= {max_mm} mm; widen --first/--last or raise --max-mm")
    return chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--first", type=int, default=0, help="first seed K (default 0)")
    parser.add_argument("--last", type=int, default=60, help="last seed K, inclusive (default 60)")
    parser.add_argument("--max-mm", type=float, default=0.6, help="largest margin selected, mm (default 0.6)")
    parser.add_argument("--count", type=int, default=6, help="how many seeds to select (default 6)")
    parser.add_argument("--report", default=None, help="write the JSON here (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        if args.first < 0 or args.last < args.first or args.count < 1:
            raise ValueError(f"need 0 <= --first <= --last and --count >= 1, got {args.first}, {args.last}, "
                             f"{args.count}")
        if args.report and Path(args.report).exists():
            raise ValueError(f"{args.report} exists; choose another --report (nothing was overwritten)")
        margins = sinus_margins_mm(args.first, args.last)
        chosen = select_small_margins(margins, args.max_mm, args.count)
    except (ValueError, SonographerError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for k, margin in margins.items():
        print(f"kidney_random_{k:<4d} sinus margin {margin:6.2f} mm{'  selected' if k in chosen else ''}")
    print(f"selected (first {args.count} with margin <= {args.max_mm} mm): {' '.join(map(str, chosen))}")
    if args.report:
        with open(args.report, "w") as file:
            json.dump({"max_mm": args.max_mm, "count": args.count, "selected": chosen,
                       "sinus_margin_mm": {f"kidney_random_{k}": m for k, m in margins.items()}}, file, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
