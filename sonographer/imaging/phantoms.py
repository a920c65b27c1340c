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

Besides these, ``<kind>_random_<seed>`` (``vessel_random_3``, ``heart_random_12``, ...) names a
randomized training phantom of that anatomy (:mod:`sonographer.imaging.random_phantoms`).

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


class GridPoints:
    """Points ``p_a[i] + p_b[j]`` (Na x Nb of them) with cheap coordinates in any rigid frame.

    ``components(R, c)`` returns the coordinates of the points in a frame whose axes are the columns
    of ``R`` (3 x 3, in Ph) and whose origin is ``c`` (3,), as three float32 arrays (Na, Nb).
    """

    def __init__(self, p_a: np.ndarray, p_b: np.ndarray) -> None:
        self.p_a = p_a
        self.p_b = p_b

    def components(self, R: np.ndarray | None = None, c: np.ndarray | None = None):
        R = np.eye(3) if R is None else np.asarray(R, dtype=float)
        c = np.zeros(3) if c is None else np.asarray(c, dtype=float)
        a = ((self.p_a - c) @ R).astype(np.float32)
        b = (self.p_b @ R).astype(np.float32)
        return tuple(a[:, i, None] + b[None, :, i] for i in range(3))


AIR = Tissue("air", None, 0.0004, 0.0)
"""Label 0 of every phantom: outside the block.  Nearly total reflection, no signal beyond."""


@dataclass(frozen=True)
class Phantom:
    """Base class of the phantoms.  Use :func:`get_phantom`; subclasses fill in the geometry.

    Attributes:
        name: built-in name (see :func:`list_phantoms`).
        kind: "vessel" | "kidney" | "heart" ("calibration" for the two calibration blocks).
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
        flat = p.reshape(-1, 3)
        return self.labels_grid(flat, np.zeros((1, 3))).reshape(p.shape[:-1])

    def labels_grid(self, p_a: np.ndarray, p_b: np.ndarray) -> np.ndarray:
        """Tissue labels (uint8 (Na, Nb)) at the points ``p_a[i] + p_b[j]``, metres in Ph.

        The B-mode model evaluates an image plane as depth offsets ``p_a`` (one per row) plus lateral
        offsets ``p_b`` (one per column); this form costs a few operations per pixel.
        """
        pts = GridPoints(np.asarray(p_a, dtype=float).reshape(-1, 3), np.asarray(p_b, dtype=float).reshape(-1, 3))
        x, y, z = pts.components()
        L, W, H = self.box_size_m
        out = ((np.abs(x) <= L / 2) & (np.abs(y) <= W / 2) & (z <= 0.0) & (z >= -H)).astype(np.uint8)
        self._paint_inclusions(pts, out)
        return out

    def _paint_inclusions(self, pts: "GridPoints", out: np.ndarray) -> None:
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

    def target_depth_m(self) -> float:
        """Depth of the target below the top surface at the target pose, metres: the organ's centre, or
        the vessel centerline's point at mid-length."""
        if self.target_kind == "point":
            return float(-self.standard_pose_Ph()[2, 3] - self.X_PhO()[2, 3])
        p, _ = self.centerline_Ph()
        return float(-p[2])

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

    def frame(self) -> np.ndarray:
        """Rotation (3, 3) whose first column is the centerline direction."""
        u = self.direction()
        v = np.cross([0.0, 0.0, 1.0], u)
        if np.linalg.norm(v) < 1e-9:
            v = np.array([0.0, 1.0, 0.0])
        v /= np.linalg.norm(v)
        return np.column_stack([u, v, np.cross(u, v)])

    def inside(self, pts: "GridPoints") -> np.ndarray:
        """True (Na, Nb) where the points lie in the lumen."""
        _, qv, qw = pts.components(self.frame(), np.asarray(self.center_Ph))
        return qv * qv + qw * qw <= np.float32((self.diameter_m / 2) ** 2)


@dataclass(frozen=True)
class VesselPhantom(Phantom):
    """Gel block with straight vessels; ``vessels[target_index]`` is the target."""

    vessels: tuple[Vessel, ...] = ()
    target_index: int = 0

    def _paint_inclusions(self, pts: GridPoints, out: np.ndarray) -> None:
        lumen = self.tissue_index("lumen")
        inside = out > 0
        for vessel in self.vessels:
            out[inside & vessel.inside(pts)] = lumen

    def centerline_Ph(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.vessels:
            raise SonographerError(f"phantom {self.name} has no vessel and no target")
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


    def standard_pose_Ph(self) -> np.ndarray:
        c = np.asarray(self.center_Ph, dtype=float)
        return probe_pose_from_vector(c[0], c[1], 0.0, 0.0, 0.0, self.yaw_rad)

    def _paint_inclusions(self, pts: GridPoints, out: np.ndarray) -> None:
        inside = out > 0
        X = self.X_PhO()
        q = pts.components(X[:3, :3], X[:3, 3])
        for name, mask in self._parts_O(q):
            out[inside & mask] = self.tissue_index(name)

    def _parts_O(self, q: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[tuple[str, np.ndarray]]:
        """Organ parts as (tissue name, mask) in painting order (later parts overwrite earlier), from
        the point coordinates ``q = (x, y, z)`` in the organ frame O."""
        raise NotImplementedError


def _ellipsoid_radius2(q: tuple[np.ndarray, ...], center: tuple[float, float, float],
                       semi_axes: tuple[float, float, float]) -> np.ndarray:
    """Squared normalised ellipsoid radius sum(((q_i - c_i) / a_i)^2) of points q = (x, y, z)."""
    out = None
    for qi, ci, ai in zip(q, center, semi_axes):
        t = (qi - np.float32(ci)) * np.float32(1.0 / ai)
        out = t * t if out is None else out + t * t
    return out


@dataclass(frozen=True)
class KidneyPhantom(OrganPhantom):
    """Lamb-kidney-like bean: an ellipsoid with a hilum notch on its +y side, in three layers.

    Attributes:
        semi_axes_m: (3,) half length, half width, half thickness of the bean, metres.
        cortex_m: cortex thickness, metres.
        sinus_fraction: semi-axes of the central sinus (fat) as a fraction of the bean's.
        hilum_radius_fraction: radius of the hilum notch as a fraction of the half width.

    The sinus is centred ``SINUS_OFFSET_FRACTION`` of the half width toward the hilum (+y_O), so the
    standard plane (y_O = 0) cuts it only near its edge: see ``sinus_margin_m``.
    """

    SINUS_OFFSET_FRACTION = 0.35
    """Offset of the sinus's centre toward the hilum (+y_O), as a fraction of the half width."""

    semi_axes_m: tuple[float, float, float] = (0.028, 0.016, 0.013)
    cortex_m: float = 0.0045
    sinus_fraction: float = 0.42
    hilum_radius_fraction: float = 0.55

    def _parts_O(self, q: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[tuple[str, np.ndarray]]:
        a = np.asarray(self.semi_axes_m)
        r_notch = self.hilum_radius_fraction * a[1]
        notch = _ellipsoid_radius2(q, (0.0, 1.05 * a[1], 0.0), (r_notch, r_notch, r_notch)) < 1.0
        bean = (_ellipsoid_radius2(q, (0.0, 0.0, 0.0), tuple(a)) <= 1.0) & ~notch
        inner = _ellipsoid_radius2(q, (0.0, 0.0, 0.0), tuple(np.maximum(a - self.cortex_m, 1e-4))) <= 1.0
        sinus_axes = tuple(self.sinus_fraction * a * np.array([1.0, 1.0, 0.9]))
        sinus = _ellipsoid_radius2(q, (0.0, self.SINUS_OFFSET_FRACTION * a[1], 0.0), sinus_axes) <= 1.0
        return [("cortex", bean), ("medulla", bean & inner), ("sinus", bean & inner & sinus)]

    @property
    def sinus_margin_m(self) -> float:
        """How far the standard plane (y_O = 0) lies inside the sinus's edge along y_O, metres:
        ``(sinus_fraction - SINUS_OFFSET_FRACTION) x half width``; negative when the plane misses the sinus.
        A probe moved more than this across the plane, away from the hilum, shows no sinus."""
        return float((self.sinus_fraction - self.SINUS_OFFSET_FRACTION) * self.semi_axes_m[1])


@dataclass(frozen=True)
class HeartPhantom(OrganPhantom):
    """Chicken-heart-like cone: a muscular wall around a left and a right ventricle.

    The outer surface is a cone-like solid of revolution about O's x axis (base at x = -L/2, apex at
    x = +L/2) with radius ``R sqrt(s)`` where s = (L/2 - x)/L (a paraboloid), squashed vertically by
    ``vertical_scale``.  The left ventricle is a narrower copy inside it, the right ventricle a
    crescent on the +y side outside the septum.

    Attributes:
        length_m: base-to-apex length, metres.
        base_radius_m: outer radius at the base, metres.
        wall_m: free-wall thickness of the left ventricle, metres.
        vertical_scale: outer shape scale along z_O (a heart resting on its side is flatter).
    """

    length_m: float = 0.034
    base_radius_m: float = 0.012
    wall_m: float = 0.0045
    vertical_scale: float = 0.85

    def _radius2(self, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Squared radius (Na, Nb) of the outer surface (times ``scale``) at axial positions x."""
        s = np.clip((np.float32(self.length_m / 2) - x) * np.float32(1.0 / self.length_m), 0.0, 1.0)
        return np.float32((scale * self.base_radius_m) ** 2) * s

    def _parts_O(self, q: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[tuple[str, np.ndarray]]:
        x, y = q[0], q[1]
        z = q[2] * np.float32(1.0 / self.vertical_scale)
        z2 = z * z
        half = self.length_m / 2
        outer_r2 = self._radius2(x)
        outer = (x >= -half) & (x <= half) & (y * y + z2 <= outer_r2)
        # Left ventricle: a narrower paraboloid shifted a little to -y, closed at the base and apex.
        lv_scale = 0.62 * (1.0 - self.wall_m / self.base_radius_m)
        y_lv = y + np.float32(0.12 * self.base_radius_m)
        r2_lv = y_lv * y_lv + z2
        lv_r2 = self._radius2(x, lv_scale)
        lv_len = (x >= -half + 0.6 * self.wall_m) & (x <= half - 1.6 * self.wall_m)
        lv = outer & lv_len & (r2_lv <= lv_r2)
        # Right ventricle: a crescent on the +y side over the basal two thirds, outside the septum.
        y_rv = y - np.float32(0.42 * self.base_radius_m)
        r2_rv = y_rv * y_rv + np.float32(1.69) * z2
        rv_len = (x >= -half + 0.6 * self.wall_m) & (x <= self.length_m / 6)
        septum_r = np.sqrt(lv_r2) + np.float32(0.5 * self.wall_m)
        rv = outer & rv_len & (r2_rv <= np.float32(0.45 ** 2) * outer_r2) & (r2_lv > septum_r * septum_r)
        return [("myocardium", outer), ("chamber", lv | rv)]


# --------------------------------------------------------------------------------------- built-ins
def _gel_tissues() -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("gel", 0.0, 1.60, 0.50),
            Tissue("lumen", None, 1.48, 0.002))


def _kidney_tissues(medulla_db: float = -11.0) -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("wax", -6.0, 1.75, 0.60),
            Tissue("cortex", 0.0, 1.62, 0.65),
            Tissue("medulla", medulla_db, 1.60, 0.55),
            Tissue("sinus", 6.0, 1.38, 0.60))


def _heart_tissues() -> tuple[Tissue, ...]:
    return (AIR,
            Tissue("wax", -6.0, 1.75, 0.60),
            Tissue("myocardium", 2.0, 1.68, 0.65),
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
            description="wax, chicken-heart-like cone 34 mm long, base radius 12 mm, centred 22 mm deep",
            center_Ph=(0.0, 0.0, -0.022), yaw_rad=0.0)
    if name == "heart_unseen":
        return HeartPhantom(
            name=name, kind="heart", material="wax", box_size_m=wax_box, target_kind="point",
            tissues=_heart_tissues(), texture=Texture(180.0, 0.3, 4.0, seed=43),
            description="wax, slimmer cone 38 mm long, base radius 10 mm, yawed -12 deg, wall 4 mm, "
                        "sparse texture",
            center_Ph=(-0.003, 0.002, -0.021), yaw_rad=np.deg2rad(-12.0),
            length_m=0.038, base_radius_m=0.010, wall_m=0.004, vertical_scale=0.9)
    if name in ("calibration_speckle", "calibration_cyst"):
        vessels = ((Vessel((0.0, 0.0, -CYST_DEPTH_M), 2 * CYST_RADIUS_M, yaw_rad=np.pi / 2),)
                   if name == "calibration_cyst" else ())
        return VesselPhantom(
            name=name, kind="calibration", material="gel", box_size_m=gel_box, target_kind="line",
            tissues=_gel_tissues(), texture=Texture(20000.0, 0.0, 0.0, seed=5),
            description="gel block with fully developed speckle" + (
                f" and an anechoic cylindrical cyst ({2 * CYST_RADIUS_M * 1e3:.0f} mm, "
                f"{CYST_DEPTH_M * 1e3:.0f} mm deep, along y_Ph)" if vessels else ""),
            vessels=vessels, target_index=0)
    from sonographer.imaging.random_phantoms import build_random_phantom, parse_random_phantom_name

    if parse_random_phantom_name(name) is not None:
        return build_random_phantom(name)
    raise SonographerError(f"unknown phantom {name!r}; known phantoms: "
                           f"{', '.join(list_phantoms(include_calibration=True))}, "
                           "and the randomized training phantoms <kind>_random_<seed> (kind vessel, kidney or heart)")


CYST_RADIUS_M = 0.003
"""Radius of the calibration cyst (``calibration_cyst``), metres."""

CYST_DEPTH_M = 0.020
"""Depth of the calibration cyst's centre below the surface, metres."""

_NAMES = ("vessel_seen", "vessel_unseen", "kidney_seen", "kidney_unseen", "heart_seen", "heart_unseen")
_CALIBRATION = ("calibration_speckle", "calibration_cyst")
_CACHE: dict[str, Phantom] = {}


def list_phantoms(include_calibration: bool = False) -> list[str]:
    """Names of the built-in phantoms; ``include_calibration`` adds the two calibration blocks
    (``calibration_speckle``: homogeneous fully developed speckle; ``calibration_cyst``: the same with
    an anechoic cylinder across the image plane, the phantom shared with the pymust validation)."""
    return list(_NAMES) + (list(_CALIBRATION) if include_calibration else [])


def get_phantom(name: str) -> Phantom:
    """Returns the built-in phantom ``name`` or the randomized one ``<kind>_random_<seed>``; an unknown
    name raises :class:`SonographerError`."""
    if name not in _CACHE:
        _CACHE[name] = _build(str(name))
    return _CACHE[name]
