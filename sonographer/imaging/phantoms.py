"""Tissue phantoms: a block of gel or wax with vessels or an embedded organ, in the phantom frame Ph.

Every phantom is a rectangular block whose frame Ph (see :mod:`sonographer.geometry`) has its origin at
the centre of the block's top surface, z up, x along the block's length.  The block spans
``x in [-L/2, L/2]``, ``y in [-W/2, W/2]``, ``z in [-H, 0]`` with ``box_size_m = (L, W, H)``.  Where the
phantom is on the table (x, y, yaw) is part of the scenario, not of the phantom.

A phantom answers three questions for the B-mode model and for the learning side:

- :meth:`Phantom.labels` -- which tissue is at points ``p_PhQ`` (an index into ``Phantom.tissues``;
  label 0 is air, outside the block);
- ``Phantom.tissues`` and ``Phantom.texture`` -- the acoustic properties of each tissue and the
  scatterer texture (density, clumps, seed) of the block;
- the ground truth: ``target_kind == "line"`` phantoms (vessels) give the target vessel's centerline
  (:meth:`Phantom.centerline_Ph`), ``target_kind == "point"`` phantoms (organs) the unique standard pose
  of the probe (:meth:`Phantom.standard_pose_Ph`: the plane through the organ's long axis, centred on
  the organ, probe face on the surface).

Built-in phantoms (:func:`list_phantoms`, :func:`get_phantom`):

========================  =====  ====================================================================
name                      block  what differs
========================  =====  ====================================================================
``vessel_seen``           gel    target vessel 1 (6.0 mm, centre 36 mm deep, horizontal); vessel 2
                                 (4.0 mm, 27 mm deep) beside it; dense fine paper-pulp texture
``vessel_unseen``         gel    target vessel 2 (3.6 mm, centre 27 mm deep, inclined 4 deg); vessel 1
                                 (6.6 mm, 36 mm); sparser scatterers with bright pulp clumps
``kidney_seen``           wax    lamb-kidney-like bean 56 x 32 x 26 mm, 24 mm deep, cortex 4.5 mm
``kidney_unseen``         wax    smaller, rounder bean 48 x 30 x 24 mm, 22 mm deep, yawed 15 deg,
                                 thinner cortex, darker medulla, coarser ginger texture
``heart_seen``            wax    chicken-heart-like cone 40 mm long, base 26 mm, 22 mm deep
``heart_unseen``          wax    longer, slimmer cone 46 x 22 mm, yawed -12 deg, thicker wall,
                                 sparser texture
========================  =====  ====================================================================

Units: metres inside, as everywhere; the table above quotes mm for reading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.errors import SonographerError
from sonographer.geometry import make_transform, probe_pose_from_vector, rot_y, rot_z


@dataclass(frozen=True)
class Tissue:
    """Acoustic properties of one tissue class.

    Attributes:
        name: tissue name ("air", "gel", "lumen", "cortex", ...).
        echogenicity_db: mean diffuse backscatter amplitude relative to a reference tissue, dB
            (20 log10 of the amplitude ratio).  ``None`` means anechoic (no scatterers: fluid, air).
        impedance_mrayl: acoustic impedance, MRayl (10^6 kg m^-2 s^-1); interfaces reflect
            ``R = ((Z2 - Z1) / (Z2 + Z1))^2`` of the intensity.
        attenuation_db_cm_mhz: attenuation coefficient, dB per cm per MHz (one way).
    """

    name: str
    echogenicity_db: float | None
    impedance_mrayl: float
    attenuation_db_cm_mhz: float


@dataclass(frozen=True)
class Texture:
    """Scatterer texture of the block (the phantom's own speckle, fixed in Ph).

    Attributes:
        scatterer_density_per_mm3: number density of sub-resolution scatterers, per mm^3.
        clump_fraction: fraction of the scattered energy carried by sparse bright clumps (paper pulp
            fibres, ginger grains); 0 gives pure fully developed speckle.
        clump_density_per_mm3: number density of the clumps, per mm^3.
        seed: seed of the scatterer field; two phantoms with equal seeds have equal speckle.
    """

    scatterer_density_per_mm3: float = 400.0
    clump_fraction: float = 0.0
    clump_density_per_mm3: float = 2.0
    seed: int = 0


AIR = Tissue("air", None, 0.0004, 0.0)
"""Label 0 of every phantom: outside the block.  Nearly total reflection, no signal beyond."""


@dataclass(frozen=True)
class Phantom:
    """Base class of the phantoms.  Use :func:`get_phantom`; subclasses fill in the geometry.

    Attributes:
        name: built-in name (see :func:`list_phantoms`).
        kind: "vessel" | "kidney" | "heart".
        material: block material, "gel" | "wax" (the station picks contact stiffness from it).
        box_size_m: (3,) block length along x_Ph, width along y_Ph, height along z_Ph, metres.
        target_kind: "line" (a vessel centerline) or "point" (a standard pose).
        tissues: tissue table; ``labels`` returns indices into it.  ``tissues[0]`` is air,
            ``tissues[1]`` the block material.
        texture: scatterer texture of the block.
        description: one line saying what this variant is.
    """

    name: str
    kind: str
    material: str
    box_size_m: np.ndarray
    target_kind: str
    tissues: tuple[Tissue, ...]
    texture: Texture
    description: str = ""

    def __post_init__(self) -> None:
        box = np.array(self.box_size_m, dtype=float).reshape(3)
        box.setflags(write=False)
        object.__setattr__(self, "box_size_m", box)

    # ----------------------------------------------------------------------------------- geometry
    def inside_block(self, p_PhQ: np.ndarray) -> np.ndarray:
        """True where points ``p_PhQ`` (..., 3), metres in Ph, lie inside the block (bool (...))."""
        p = np.asarray(p_PhQ, dtype=float)
        L, W, H = self.box_size_m
        return ((np.abs(p[..., 0]) <= L / 2) & (np.abs(p[..., 1]) <= W / 2)
                & (p[..., 2] <= 0.0) & (p[..., 2] >= -H))

    def labels(self, p_PhQ: np.ndarray) -> np.ndarray:
        """Tissue labels (uint8 (...)) at points ``p_PhQ`` (..., 3), metres in Ph; 0 outside the block."""
        p = np.asarray(p_PhQ, dtype=float)
        out = np.where(self.inside_block(p), 1, 0).astype(np.uint8)
        self._paint_inclusions(p, out)
        return out

    def _paint_inclusions(self, p: np.ndarray, out: np.ndarray) -> None:
        """Writes the labels of the inclusions (vessels, organ parts) into ``out`` where inside."""
        raise NotImplementedError

    def tissue_index(self, name: str) -> int:
        """Index of the tissue called ``name`` in ``tissues``."""
        for i, tissue in enumerate(self.tissues):
            if tissue.name == name:
                return i
        raise SonographerError(f"phantom {self.name} has no tissue {name!r}; it has "
                               f"{', '.join(t.name for t in self.tissues)}")

    # ------------------------------------------------------------------------------ ground truth
    def centerline_Ph(self) -> tuple[np.ndarray, np.ndarray]:
        """Target vessel centerline: a point ``p_PhC`` (3,) on it (at the block's mid-length) and its
        unit direction (3,) with a positive x component, metres in Ph.  Only for "line" targets."""
        raise SonographerError(f"phantom {self.name} has a point target; use standard_pose_Ph()")

    def standard_pose_Ph(self) -> np.ndarray:
        """Standard probe pose ``X_PhI`` (4, 4): image plane through the organ's long axis, centred
        on the organ, probe face on the top surface.  Only for "point" targets."""
        raise SonographerError(f"phantom {self.name} has a line target; use centerline_Ph()")

    def target_pose_Ph(self) -> np.ndarray:
        """A probe pose ``X_PhI`` (4, 4) that shows the target: the standard pose of an organ, or for a
        vessel the longitudinal view (image plane containing the centerline) centred at mid-length."""
        if self.target_kind == "point":
            return self.standard_pose_Ph()
        p, u = self.centerline_Ph()
        yaw = float(np.arctan2(u[1], u[0]))
        return probe_pose_from_vector(p[0], p[1], 0.0, 0.0, 0.0, yaw)


# ---------------------------------------------------------------------------------------- vessels
@dataclass(frozen=True)
class Vessel:
    """A straight round hole through the gel, filled with water.

    Attributes:
        center_Ph: (3,) a point on the centerline at x_Ph = 0, metres (z = -depth of the centre).
        diameter_m: lumen diameter, metres.
        inclination_rad: angle of the centerline above the horizontal in the x-z plane (rotation
            about y_Ph; positive makes the vessel shallower towards +x), radians.
        yaw_rad: direction of the centerline in the x-y plane, radians from x_Ph.
    """

    center_Ph: tuple[float, float, float]
    diameter_m: float
    inclination_rad: float = 0.0
    yaw_rad: float = 0.0

    def direction(self) -> np.ndarray:
        """Unit direction (3,) of the centerline in Ph."""
        u = rot_z(self.yaw_rad) @ rot_y(-self.inclination_rad) @ np.array([1.0, 0.0, 0.0])
        return u / np.linalg.norm(u)

    def distance_to_axis(self, p: np.ndarray) -> np.ndarray:
        """Distance (...) of points p (..., 3) from the centerline, metres."""
        d = p - np.asarray(self.center_Ph)
        u = self.direction()
        along = d @ u
        return np.linalg.norm(d - along[..., None] * u, axis=-1)


@dataclass(frozen=True)
class VesselPhantom(Phantom):
    """Gel block with straight vessels; ``vessels[target_index]`` is the target."""

    vessels: tuple[Vessel, ...] = ()
    target_index: int = 0

    def _paint_inclusions(self, p: np.ndarray, out: np.ndarray) -> None:
        lumen = self.tissue_index("lumen")
        inside = out > 0
        for vessel in self.vessels:
            out[inside & (vessel.distance_to_axis(p) <= vessel.diameter_m / 2)] = lumen

    def centerline_Ph(self) -> tuple[np.ndarray, np.ndarray]:
        vessel = self.vessels[self.target_index]
        return np.asarray(vessel.center_Ph, dtype=float).copy(), vessel.direction()


# ------------------------------------------------------------------------------------------ organs
@dataclass(frozen=True)
class OrganPhantom(Phantom):
    """Wax block holding one organ; subclasses give its parts in the organ frame O.

    The organ frame O has its origin at the organ's centre, x along its long axis.  ``X_PhO`` is the
    translation ``center_Ph`` and the rotation ``Rz(yaw_rad)``; the standard plane is the vertical
    plane through O's x axis.
    """

    center_Ph: tuple[float, float, float] = (0.0, 0.0, -0.024)
    yaw_rad: float = 0.0

    def X_PhO(self) -> np.ndarray:
        """Pose (4, 4) of the organ frame O in Ph."""
        return make_transform(rot_z(self.yaw_rad), np.asarray(self.center_Ph, dtype=float))

    def points_O(self, p: np.ndarray) -> np.ndarray:
        """Points p (..., 3) in Ph expressed in the organ frame O."""
        X = self.X_PhO()
        return (p - X[:3, 3]) @ X[:3, :3]

    def standard_pose_Ph(self) -> np.ndarray:
        c = np.asarray(self.center_Ph, dtype=float)
        return probe_pose_from_vector(c[0], c[1], 0.0, 0.0, 0.0, self.yaw_rad)

    def _paint_inclusions(self, p: np.ndarray, out: np.ndarray) -> None:
        inside = out > 0
        q = self.points_O(p)
        for name, mask in self._parts_O(q):
            out[inside & mask] = self.tissue_index(name)

    def _parts_O(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """Organ parts as (tissue name, mask) in painting order (later parts overwrite earlier)."""
        raise NotImplementedError


def _ellipsoid_radius(q: np.ndarray, center: tuple[float, float, float],
                      semi_axes: tuple[float, float, float]) -> np.ndarray:
    """Normalised ellipsoid radius sqrt(sum(((q - c) / a)^2)) (...) of points q (..., 3)."""
    d = (q - np.asarray(center)) / np.asarray(semi_axes)
    return np.sqrt(np.sum(d * d, axis=-1))


@dataclass(frozen=True)
class KidneyPhantom(OrganPhantom):
    """Lamb-kidney-like bean: an ellipsoid with a hilum notch on its +y side, in three layers.

    Attributes:
        semi_axes_m: (3,) half length, half width, half thickness of the bean, metres.
        cortex_m: cortex thickness, metres.
        sinus_fraction: semi-axes of the central sinus (fat) as a fraction of the bean's.
        hilum_radius_fraction: radius of the hilum notch as a fraction of the half width.
    """

    semi_axes_m: tuple[float, float, float] = (0.028, 0.016, 0.013)
    cortex_m: float = 0.0045
    sinus_fraction: float = 0.42
    hilum_radius_fraction: float = 0.55

    def _parts_O(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        a = np.asarray(self.semi_axes_m)
        rho = _ellipsoid_radius(q, (0.0, 0.0, 0.0), tuple(a))
        hilum_c = np.array([0.0, a[1] * 1.05, 0.0])
        notch = np.linalg.norm(q - hilum_c, axis=-1) < self.hilum_radius_fraction * a[1]
        bean = (rho <= 1.0) & ~notch
        inner = _ellipsoid_radius(q, (0.0, 0.0, 0.0), tuple(np.maximum(a - self.cortex_m, 1e-4))) <= 1.0
        sinus_c = (0.0, 0.35 * a[1], 0.0)
        sinus = _ellipsoid_radius(q, sinus_c, tuple(self.sinus_fraction * a * np.array([1.0, 1.0, 0.9]))) <= 1.0
        return [("cortex", bean), ("medulla", bean & inner), ("sinus", bean & inner & sinus)]


@dataclass(frozen=True)
class HeartPhantom(OrganPhantom):
    """Chicken-heart-like cone: a muscular wall around a left and a right ventricle.

    The outer surface is a cone-like solid of revolution about O's x axis (base at x = -L/2, apex at
    x = +L/2) with radius ``R (s)^0.6`` where s = (L/2 - x)/L, squashed vertically by
    ``vertical_scale``.  The left ventricle is a narrower copy inside it, the right ventricle a
    crescent on the +y side outside the septum.

    Attributes:
        length_m: base-to-apex length, metres.
        base_radius_m: outer radius at the base, metres.
        wall_m: free-wall thickness of the left ventricle, metres.
        vertical_scale: outer shape scale along z_O (a heart resting on its side is flatter).
    """

    length_m: float = 0.040
    base_radius_m: float = 0.013
    wall_m: float = 0.0045
    vertical_scale: float = 0.85

    def _radius(self, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
        s = np.clip((self.length_m / 2 - x) / self.length_m, 0.0, 1.0)
        return scale * self.base_radius_m * np.power(s, 0.6)

    def _parts_O(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        x, y, z = q[..., 0], q[..., 1], q[..., 2] / self.vertical_scale
        r = np.sqrt(y * y + z * z)
        in_length = (x >= -self.length_m / 2) & (x <= self.length_m / 2)
        outer = in_length & (r <= self._radius(x))
        # Left ventricle: shifted a little to -y, closed by wall at the base and the apex.
        lv_scale = 1.0 - self.wall_m / self.base_radius_m
        y_lv = y + 0.12 * self.base_radius_m
        r_lv = np.sqrt(y_lv * y_lv + z * z)
        lv_len = (x >= -self.length_m / 2 + 0.6 * self.wall_m) & (x <= self.length_m / 2 - 1.6 * self.wall_m)
        lv = outer & lv_len & (r_lv <= 0.62 * self._radius(x, lv_scale))
        # Right ventricle: crescent on the +y side, over the basal two thirds.
        y_rv = y - 0.42 * self.base_radius_m
        r_rv = np.sqrt(y_rv * y_rv + (1.3 * z) ** 2)
        rv_len = (x >= -self.length_m / 2 + 0.6 * self.wall_m) & (x <= self.length_m / 6)
        septum = r_lv <= 0.62 * self._radius(x, lv_scale) + 0.5 * self.wall_m
        rv = outer & rv_len & (r_rv <= 0.45 * self._radius(x)) & ~septum
        return [("myocardium", outer), ("chamber", lv | rv)]


# --------------------------------------------------------------------------------------- built-ins
def _gel_tissues() -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("gel", 0.0, 1.60, 0.50),
            Tissue("lumen", None, 1.48, 0.002))


def _kidney_tissues(medulla_db: float = -11.0) -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("wax", -4.0, 1.75, 0.90),
            Tissue("cortex", -1.0, 1.62, 0.80),
            Tissue("medulla", medulla_db, 1.60, 0.70),
            Tissue("sinus", 6.0, 1.38, 0.60))


def _heart_tissues() -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("wax", -4.0, 1.75, 0.90),
            Tissue("myocardium", 1.0, 1.68, 0.90),
            Tissue("chamber", -30.0, 1.58, 0.20))


def _build(name: str) -> Phantom:
    gel_box = np.array([0.160, 0.100, 0.060])
    wax_box = np.array([0.120, 0.080, 0.060])
    if name == "vessel_seen":
        return VesselPhantom(
            name=name, kind="vessel", material="gel", box_size_m=gel_box, target_kind="line",
            tissues=_gel_tissues(), texture=Texture(500.0, 0.0, 0.0, seed=11),
            description="gel, target vessel 1 (6.0 mm at 36 mm), vessel 2 (4.0 mm at 27 mm), fine texture",
            vessels=(Vessel((0.0, -0.012, -0.036), 0.0060), Vessel((0.0, 0.016, -0.027), 0.0040)),
            target_index=0)
    if name == "vessel_unseen":
        return VesselPhantom(
            name=name, kind="vessel", material="gel", box_size_m=gel_box, target_kind="line",
            tissues=_gel_tissues(), texture=Texture(150.0, 0.25, 3.0, seed=23),
            description="gel, target vessel 2 (3.6 mm at 27 mm, inclined 4 deg), vessel 1 (6.6 mm at 36 mm), "
                        "sparse texture with pulp clumps",
            vessels=(Vessel((0.0, -0.014, -0.036), 0.0066), Vessel((0.0, 0.012, -0.027), 0.0036,
                                                                   inclination_rad=np.deg2rad(4.0))),
            target_index=1)
    if name == "kidney_seen":
        return KidneyPhantom(
            name=name, kind="kidney", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=_kidney_tissues(), texture=Texture(400.0, 0.1, 2.0, seed=31),
            description="wax, lamb-kidney-like bean 56 x 32 x 26 mm centred 24 mm deep, cortex 4.5 mm",
            center_Ph=(0.0, 0.0, -0.024), yaw_rad=0.0)
    if name == "kidney_unseen":
        return KidneyPhantom(
            name=name, kind="kidney", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=_kidney_tissues(medulla_db=-15.0), texture=Texture(200.0, 0.3, 4.0, seed=37),
            description="wax, rounder bean 48 x 30 x 24 mm centred 22 mm deep, yawed 15 deg, cortex 3.5 mm, "
                        "coarse texture",
            center_Ph=(0.004, -0.003, -0.022), yaw_rad=np.deg2rad(15.0),
            semi_axes_m=(0.024, 0.015, 0.012), cortex_m=0.0035, sinus_fraction=0.38)
    if name == "heart_seen":
        return HeartPhantom(
            name=name, kind="heart", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=_heart_tissues(), texture=Texture(400.0, 0.1, 2.0, seed=41),
            description="wax, chicken-heart-like cone 40 mm long, base radius 13 mm, centred 22 mm deep",
            center_Ph=(0.0, 0.0, -0.022), yaw_rad=0.0)
    if name == "heart_unseen":
        return HeartPhantom(
            name=name, kind="heart", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=_heart_tissues(), texture=Texture(180.0, 0.3, 4.0, seed=43),
            description="wax, slimmer cone 46 mm long, base radius 11 mm, yawed -12 deg, wall 5.5 mm, "
                        "sparse texture",
            center_Ph=(-0.003, 0.002, -0.021), yaw_rad=np.deg2rad(-12.0),
            length_m=0.046, base_radius_m=0.011, wall_m=0.0055, vertical_scale=0.9)
    raise SonographerError(f"unknown phantom {name!r}; known phantoms: {', '.join(list_phantoms())}")


_NAMES = ("vessel_seen", "vessel_unseen", "kidney_seen", "kidney_unseen", "heart_seen", "heart_unseen")
_CACHE: dict[str, Phantom] = {}


def list_phantoms() -> list[str]:
    """Names of the built-in phantoms."""
    return list(_NAMES)


def get_phantom(name: str) -> Phantom:
    """Returns the built-in phantom ``name``; an unknown name raises :class:`SonographerError`."""
    if name not in _CACHE:
        _CACHE[name] = _build(str(name))
    return _CACHE[name]
