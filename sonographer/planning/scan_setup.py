"""A scenario made ready for one scan: the phantom and its placement on the table, the imaging preset of
its anatomy, and the live image size of the reward model.

``sonographer scan`` and the experiment trials (:mod:`sonographer.planning.scan_trial`) both go through
:func:`place_phantom` and :func:`match_live_image_size`, so that a phantom is placed one way only.
Units: the placement is given at the edge in mm and degrees (the scenario's ``phantom`` section).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from sonographer.errors import ConfigError
from sonographer.scenario import Scenario

TABLE_X_RANGE_MM = (-300.0, 1000.0)
"""x of the table top in W, mm (sdf/table.sdf: 1.3 m long, centred 0.35 m in front of the robot)."""
TABLE_Y_RANGE_MM = (-600.0, 600.0)
"""y of the table top in W, mm (1.2 m wide, centred on the robot)."""
YAW_RANGE_DEG = (-180.0, 180.0)
"""Phantom yaw about the table normal z_W, degrees."""


def check_placement(yaw_deg: float | None = None, x_mm: float | None = None, y_mm: float | None = None,
                    flags: tuple[str, str, str] = ("yaw_deg", "x_mm", "y_mm")) -> None:
    """Raises :class:`ConfigError` (one line naming ``flags``) for a non-finite placement or one off the
    table: yaw in [-180, 180] deg, x in [-300, 1000] mm, y in [-600, 600] mm (None: not given)."""
    for value, flag, (lo, hi), unit in ((yaw_deg, flags[0], YAW_RANGE_DEG, "deg"),
                                        (x_mm, flags[1], TABLE_X_RANGE_MM, "mm"),
                                        (y_mm, flags[2], TABLE_Y_RANGE_MM, "mm")):
        if value is None:
            continue
        if not math.isfinite(value):
            raise ConfigError(f"{flag} {value} must be a finite number")
        if not lo <= value <= hi:
            raise ConfigError(f"{flag} {value:g} must be in [{lo:g}, {hi:g}] {unit}"
                              + ("" if unit == "deg" else " (on the table top)"))


def place_phantom(scenario: Scenario, name: str | None = None, yaw_deg: float | None = None,
                  x_mm: float | None = None, y_mm: float | None = None) -> Scenario:
    """``scenario`` with the phantom ``name`` placed at (``x_mm``, ``y_mm``) on the table and turned by
    ``yaw_deg`` about the table normal (None keeps the scenario's value).

    A new phantom (``name`` given) is imaged with its anatomy's preset ("vascular" for vessels, "exvivo"
    for the wax organs), as the experiments image it.  The rest of the scenario is kept.

    Raises:
        SonographerError: an unknown phantom name, a non-finite or off-table placement.
    """
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import default_preset_name

    check_placement(yaw_deg, x_mm, y_mm)
    placement = scenario.phantom
    changes = {k: v for k, v in (("name", name), ("yaw_deg", yaw_deg), ("x_mm", x_mm), ("y_mm", y_mm))
               if v is not None}
    out = dataclasses.replace(scenario, phantom=dataclasses.replace(placement, **changes))
    if name is not None:
        kind = get_phantom(name).kind
        out = dataclasses.replace(out, imaging=dataclasses.replace(out.imaging, preset=default_preset_name(kind)))
    return out


def explicit_imaging_size(scenario_path: str | Path) -> bool:
    """True when the scenario file itself sets ``imaging.rows`` or ``imaging.cols``."""
    import yaml

    try:
        raw = yaml.safe_load(Path(scenario_path).read_text()) or {}
    except (OSError, yaml.YAMLError):
        return False
    imaging = raw.get("imaging") if isinstance(raw, dict) else None
    return isinstance(imaging, dict) and ("rows" in imaging or "cols" in imaging)


def match_live_image_size(scenario: Scenario, scorer, scenario_path: str | Path) -> None:
    """Sets ``scenario.imaging.rows/cols`` (in place) to the reward model's image size, unless the
    scenario file sets them (then a mismatch is the user's to fix and the acquisition diagram refuses
    it with a clear error)."""
    if not explicit_imaging_size(scenario_path):
        scenario.imaging.rows, scenario.imaging.cols = (int(v) for v in scorer.image_shape)


REGION_SOURCES = ("operator", "given", "whole_face")
"""How a scan's region was made: drawn by the operator model, given as three points, or the top face
less ``scan.margin_mm`` (the default while ``scan.region_mm`` is empty)."""


def region_source(scenario: Scenario) -> str:
    """How the scenario's own region was made: "given" when it holds three points in ``scan.region_mm``,
    else "whole_face" (only :func:`set_scan_region` knows of an operator-drawn region)."""
    return "given" if scenario.scan.region_mm else "whole_face"


def check_region_mm(region_mm, box_size_m, flag: str = "--region-mm") -> list[list[float]]:
    """``region_mm`` (six numbers X1 Y1 X2 Y2 X3 Y3, or three [x, y] pairs; phantom frame Ph, mm) as
    three [x, y] points, after checking they are finite, on the phantom's top face of size
    ``box_size_m`` (3,) metres, and span a parallelogram.

    Raises:
        ConfigError: one line naming ``flag``.
    """
    import numpy as np

    from sonographer.errors import SonographerError
    from sonographer.planning.scan_path import check_region_on_surface

    values = np.asarray(region_mm, dtype=float).ravel()
    if values.size != 6:
        raise ConfigError(f"{flag} needs six numbers X1 Y1 X2 Y2 X3 Y3 (phantom frame, mm), got {values.size}")
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"{flag} {' '.join(f'{v:g}' for v in values)} must be finite numbers")
    points = values.reshape(3, 2)
    try:
        check_region_on_surface(np.column_stack([points * 1e-3, np.zeros(3)]), box_size_m)
    except SonographerError as err:
        raise ConfigError(f"{flag}: {err}") from None
    e1, e3 = points[0] - points[1], points[2] - points[1]
    if min(np.linalg.norm(e1), np.linalg.norm(e3)) < 1.0 or abs(e1[0] * e3[1] - e1[1] * e3[0]) < 1.0:
        raise ConfigError(f"{flag}: the three points must be distinct and not collinear (a parallelogram "
                          f"P1, P2, P3 of at least 1 mm^2)")
    return [[float(x), float(y)] for x, y in points]


def set_scan_region(scenario: Scenario, region_mm=None, operator: bool = False,
                    operator_seed: int = 0) -> tuple[Scenario, str]:
    """``scenario`` with its sweep region set, and how the region was made (one of :data:`REGION_SOURCES`).

    Args:
        region_mm: six numbers or three [x, y] points (phantom frame Ph, mm) for ``scan.region_mm``.
        operator: draw the region with the operator model
            (:func:`sonographer.planning.operator_region.operator_region_Ph`) for the scenario's phantom.
        operator_seed: seed of the operator's imprecision (equal seeds give equal regions).

    Neither given: the scenario is returned as it is ("given" if it holds ``scan.region_mm``, else
    "whole_face").

    Raises:
        ConfigError: both given, or bad points (see :func:`check_region_mm`).
        SonographerError: no operator region for this phantom.
    """
    from sonographer.imaging.phantoms import get_phantom

    if region_mm is not None and operator:
        raise ConfigError("give --region-mm or --operator-region, not both")
    if region_mm is None and not operator:
        return scenario, region_source(scenario)
    phantom = get_phantom(scenario.phantom.name)
    if operator:
        from sonographer.planning.operator_region import operator_region_Ph, region_mm as to_mm

        points, source = to_mm(operator_region_Ph(phantom, seed=operator_seed)), "operator"
    else:
        points, source = check_region_mm(region_mm, phantom.box_size_m), "given"
    scan = dataclasses.replace(scenario.scan, region_mm=points)
    return dataclasses.replace(scenario, scan=scan), source
