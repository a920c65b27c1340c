"""Model helpers: the package map and the phantom bodies generated from the phantom library.

The phantom's block size comes from ``sonographer.imaging.phantoms`` and its pose from the scenario, so
its SDF is generated at build time.  The block is a *compliant hydroelastic* box: the rigid probe
presses into it and Drake computes a contact patch with a pressure field (Drake's hydroelastic
contact).  Moduli are "simulation-safe": realistic in order of magnitude for a firm gelatin phantom
(the paper's 175 g/L gelatin) and much softer than real candle wax (whose Young's modulus is about
0.1-0.2 GPa), so that the 2 ms discrete step stays stable; see docs/station.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import sdf_dir

PACKAGE_NAME = "sonographer"


@dataclass(frozen=True)
class ContactMaterial:
    """Compliant-contact properties of a phantom material.

    Attributes:
        hydroelastic_modulus_pa: Drake hydroelastic modulus E (pressure at the deepest point of the
            block's pressure field), Pa.
        relaxation_time_s: SAP dissipation time scale, s.
        friction: Coulomb friction coefficient (with ultrasound coupling gel on the surface).
        rgba: display colour.
    """

    hydroelastic_modulus_pa: float
    relaxation_time_s: float
    friction: float
    rgba: tuple[float, float, float, float]


MATERIALS: dict[str, ContactMaterial] = {
    "gel": ContactMaterial(hydroelastic_modulus_pa=8.0e5, relaxation_time_s=0.01, friction=0.1,
                           rgba=(0.85, 0.75, 0.6, 0.55)),
    "wax": ContactMaterial(hydroelastic_modulus_pa=2.5e6, relaxation_time_s=0.01, friction=0.1,
                           rgba=(0.95, 0.92, 0.8, 0.7)),
}


def add_package(parser) -> None:
    """Registers ``package://sonographer/`` (this folder) with a Drake ``Parser``."""
    if not parser.package_map().Contains(PACKAGE_NAME):
        parser.package_map().Add(PACKAGE_NAME, str(sdf_dir()))


def phantom_sdf(box_size_m: np.ndarray, material: str, modulus_pa: float = 0.0,
                model_name: str = "phantom") -> str:
    """SDF text of a phantom block with its body frame at the centre of the top surface (frame Ph).

    Args:
        box_size_m: (3,) length along x_Ph, width along y_Ph, height along z_Ph, metres.
        material: "gel" or "wax" (see :data:`MATERIALS`).
        modulus_pa: overrides the material's hydroelastic modulus when > 0, Pa.
        model_name: the SDF model name.
    """
    if material not in MATERIALS:
        raise ValueError(f"unknown phantom material {material!r}; known: {sorted(MATERIALS)}")
    m = MATERIALS[material]
    E = modulus_pa if modulus_pa > 0 else m.hydroelastic_modulus_pa
    L, W, H = (float(v) for v in box_size_m)
    rgba = " ".join(f"{c:g}" for c in m.rgba)
    return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{model_name}">
    <link name="phantom_block">
      <inertial><pose>0 0 {-H / 2} 0 0 0</pose><mass>1.0</mass></inertial>
      <visual name="block">
        <pose>0 0 {-H / 2} 0 0 0</pose>
        <geometry><box><size>{L} {W} {H}</size></box></geometry>
        <material><diffuse>{rgba}</diffuse></material>
      </visual>
      <collision name="block_collision">
        <pose>0 0 {-H / 2} 0 0 0</pose>
        <geometry><box><size>{L} {W} {H}</size></box></geometry>
        <drake:proximity_properties>
          <drake:compliant_hydroelastic/>
          <drake:hydroelastic_modulus>{E}</drake:hydroelastic_modulus>
          <drake:mesh_resolution_hint>0.01</drake:mesh_resolution_hint>
          <drake:relaxation_time>{m.relaxation_time_s}</drake:relaxation_time>
          <drake:mu_dynamic>{m.friction}</drake:mu_dynamic>
          <drake:mu_static>{m.friction}</drake:mu_static>
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
"""
