"""Randomized training phantoms: ``<kind>_random_<seed>`` (domain randomization for the reward).

The reward model of one anatomy sees, by default, demonstrations on a single phantom: one geometry,
one scatterer texture.  MI-GPSR's domain encoder then has nothing but augmentation to tell domains
apart.  These phantoms give it more: each name ``vessel_random_7``, ``kidney_random_3``,
``heart_random_12`` (any non-negative seed) is a phantom of that anatomy whose geometry and texture
are drawn, from the seed alone, out of the ranges below.  Equal names give equal phantoms.

The ranges were written down once, before any model was trained on these phantoms, to span what
varies between the seen and unseen built-in phantoms (and somewhat beyond): they contain both, so a
model trained on random phantoms is tested on the unseen ones as on new draws from the same family,
which is what the paper's volunteer experiment does (three training volunteers, three unseen ones).
No random phantom equals a built-in one (other draws, other texture seeds).

Ranges (uniform unless "log-uniform"; mm and degrees for reading, metres and radians inside):

- texture, every kind: scatterer density 150-1000 per mm^3 (log-uniform), clump fraction 0-0.3,
  clump density 1.5-4 per mm^3; texture seed ``100000 + 97 * kind_index + seed``.
- vessel (gel block as the built-ins, two horizontal-ish vessels about 27 mm apart across the
  block): target diameter 3.5-7 mm, centre 24-40 mm deep, inclination -5..5 deg; the other vessel
  3-7 mm, 24-40 mm deep, inclination -5..5 deg; which side the target lies on is drawn too.
- kidney: half length 22-30 mm, half width 14-17 mm, half thickness 11-14 mm, cortex 3-5 mm, sinus
  fraction 0.36-0.44, medulla -16..-10 dB; centre offset -4..4 mm in x and y, depth 20-26 mm, yaw
  -20..20 deg.
- heart: length 32-40 mm, base radius 9-13 mm, wall 3.5-5 mm, vertical scale 0.8-0.95; centre offset
  -4..4 mm in x and y, depth 19-24 mm, yaw -20..20 deg.
"""

from __future__ import annotations

import re

import numpy as np

from sonographer.errors import SonographerError
from sonographer.imaging import phantoms as ph

RANDOM_KINDS: tuple[str, ...] = ("vessel", "kidney", "heart")
"""Anatomies that have randomized phantoms."""

_NAME = re.compile(r"^(vessel|kidney|heart)_random_(0|[1-9]\d{0,8})$")  # one name per phantom: no leading zeros


def random_phantom_name(kind: str, seed: int) -> str:
    """The name of the randomized phantom of ``kind`` drawn with ``seed`` (e.g. ``heart_random_3``)."""
    if kind not in RANDOM_KINDS:
        raise SonographerError(f"no randomized phantoms of kind {kind!r}; kinds: {', '.join(RANDOM_KINDS)}")
    if int(seed) < 0:
        raise SonographerError(f"a randomized phantom's seed must be >= 0, got {seed}")
    return f"{kind}_random_{int(seed)}"


def parse_random_phantom_name(name: str) -> tuple[str, int] | None:
    """``(kind, seed)`` if ``name`` names a randomized phantom, else None."""
    match = _NAME.match(str(name))
    return (match.group(1), int(match.group(2))) if match else None


def build_random_phantom(name: str):
    """Builds the randomized phantom ``name`` (``<kind>_random_<seed>``); see the module docstring."""
    parsed = parse_random_phantom_name(name)
    if parsed is None:
        raise SonographerError(f"{name!r} is not a randomized phantom name (<kind>_random_<seed>, "
                               f"kind one of {', '.join(RANDOM_KINDS)})")
    kind, seed = parsed
    kind_index = RANDOM_KINDS.index(kind)
    rng = np.random.default_rng([20261217, kind_index, seed])
    texture = ph.Texture(float(np.exp(rng.uniform(np.log(150.0), np.log(1000.0)))),
                         float(rng.uniform(0.0, 0.3)), float(rng.uniform(1.5, 4.0)),
                         seed=100000 + 97 * kind_index + seed)
    summary = (f"randomized {kind} (seed {seed}); texture {texture.scatterer_density_per_mm3:.0f}/mm^3, "
               f"clumps {texture.clump_fraction:.2f}")
    gel_box = np.array([0.160, 0.100, 0.060])
    wax_box = np.array([0.120, 0.080, 0.060])
    mm, deg = 1e-3, np.pi / 180.0
    if kind == "vessel":
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        separation = rng.uniform(24.0, 30.0) * mm
        target = ph.Vessel((0.0, side * separation / 2, -rng.uniform(24.0, 40.0) * mm),
                           rng.uniform(3.5, 7.0) * mm, inclination_rad=rng.uniform(-5.0, 5.0) * deg)
        other = ph.Vessel((0.0, -side * separation / 2, -rng.uniform(24.0, 40.0) * mm),
                          rng.uniform(3.0, 7.0) * mm, inclination_rad=rng.uniform(-5.0, 5.0) * deg)
        return ph.VesselPhantom(
            name=name, kind="vessel", material="gel", box_size_m=gel_box, target_kind="line",
            tissues=ph._gel_tissues(), texture=texture, vessels=(target, other), target_index=0,
            description=(f"{summary}; target vessel {target.diameter_m / mm:.1f} mm at "
                         f"{-target.center_Ph[2] / mm:.0f} mm, other {other.diameter_m / mm:.1f} mm at "
                         f"{-other.center_Ph[2] / mm:.0f} mm"))
    offset = rng.uniform(-4.0, 4.0, 2) * mm
    yaw = rng.uniform(-20.0, 20.0) * deg
    if kind == "kidney":
        semi = (rng.uniform(22.0, 30.0) * mm, rng.uniform(14.0, 17.0) * mm, rng.uniform(11.0, 14.0) * mm)
        center = (offset[0], offset[1], -rng.uniform(20.0, 26.0) * mm)
        return ph.KidneyPhantom(
            name=name, kind="kidney", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=ph._kidney_tissues(medulla_db=rng.uniform(-16.0, -10.0)), texture=texture,
            center_Ph=center, yaw_rad=yaw, semi_axes_m=semi, cortex_m=rng.uniform(3.0, 5.0) * mm,
            sinus_fraction=rng.uniform(0.36, 0.44),
            description=(f"{summary}; bean {2 * semi[0] / mm:.0f} x {2 * semi[1] / mm:.0f} x "
                         f"{2 * semi[2] / mm:.0f} mm, {-center[2] / mm:.0f} mm deep, yawed {yaw / deg:.0f} deg"))
    length = rng.uniform(32.0, 40.0) * mm
    radius = rng.uniform(9.0, 13.0) * mm
    wall = rng.uniform(3.5, 5.0) * mm
    vertical = rng.uniform(0.8, 0.95)
    center = (offset[0], offset[1], -rng.uniform(19.0, 24.0) * mm)
    return ph.HeartPhantom(
        name=name, kind="heart", material="wax", box_size_m=wax_box, target_kind="point",
        tissues=ph._heart_tissues(), texture=texture, center_Ph=center, yaw_rad=yaw,
        length_m=length, base_radius_m=radius, wall_m=wall, vertical_scale=vertical,
        description=(f"{summary}; cone {length / mm:.0f} mm long, base radius {radius / mm:.1f} mm, "
                     f"{-center[2] / mm:.0f} mm deep, yawed {yaw / deg:.0f} deg"))
