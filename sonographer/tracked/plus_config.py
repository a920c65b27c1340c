"""PLUS toolkit device-set configuration files (``PlusDeviceSet_*.xml``): calibrations and reconstruction settings.

Reads the two parts sonographer uses:

- ``CoordinateDefinitions/Transform`` elements (``From``, ``To``, ``Matrix`` 4 x 4 row-major): fixed
  calibrations such as ``ImageToProbe``.  PLUS units: millimetres; an ``Image`` frame is in pixels, so
  ``ImageToProbe`` carries the pixel spacing in its columns.
- the ``VolumeReconstruction`` element (output spacing in mm, clip rectangle in pixels,
  interpolation, compounding mode, hole filling) as :class:`VolumeReconstructionSettings`, which
  :func:`config_from_plus` turns into the compounding core's plain
  :class:`~sonographer.tracked.compounding_config.CompoundingConfig` in SI units (and
  :func:`plus_settings` back, for :func:`write_plus_config`).  The core never reads XML itself.

Errors name the file and the element or attribute and raise :class:`sonographer.errors.ConfigError`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sonographer.errors import ConfigError
from sonographer.tracked.compounding_config import HOLE_FILLING_TYPES, CompoundingConfig, HoleFillingElement

INTERPOLATIONS = {"LINEAR": "linear", "NEAREST_NEIGHBOR": "nearest"}
COMPOUNDINGS = {"MEAN": "mean", "MAXIMUM": "maximum", "LATEST": "latest"}


@dataclass
class VolumeReconstructionSettings:
    """The ``VolumeReconstruction`` element, in PLUS units (mm, pixels).

    Attributes:
        output_spacing_mm: (3,) voxel size.
        clip_rectangle_origin_px / clip_rectangle_size_px: (2,) clip rectangle (x = column, y = row)
            in pixels, or None for the whole image.
        interpolation: ``"linear"`` or ``"nearest"``.
        compounding: ``"mean"``, ``"maximum"`` or ``"latest"``.
        fill_holes: whether hole filling runs after compounding.
        hole_filling: the hole-filling elements (tried in order).
        output_origin_mm / output_extent: an explicit grid instead of the automatic one, or None.
        image_frame / reference_frame: coordinate frame names (default ``Image``, ``Reference``).
        skip_interval: use every n-th frame.
        pixel_rejection_threshold: pixels darker than this are not pasted, or None.
        fan_angles_deg / fan_origin_px / fan_radius_start_px / fan_radius_stop_px: curvilinear fan
            clipping (FanAnglesDeg, FanOriginPixel, FanRadiusStartPixel, FanRadiusStopPixel), or None.
    """

    output_spacing_mm: np.ndarray
    clip_rectangle_origin_px: np.ndarray | None = None
    clip_rectangle_size_px: np.ndarray | None = None
    interpolation: str = "linear"
    compounding: str = "mean"
    fill_holes: bool = False
    hole_filling: list[HoleFillingElement] = field(default_factory=list)
    output_origin_mm: np.ndarray | None = None
    output_extent: np.ndarray | None = None
    image_frame: str = "Image"
    reference_frame: str = "Reference"
    skip_interval: int = 1
    pixel_rejection_threshold: float | None = None
    fan_angles_deg: np.ndarray | None = None
    fan_origin_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    fan_radius_start_px: float = 0.0
    fan_radius_stop_px: float = 500.0


@dataclass
class PlusDeviceSet:
    """The parts of a PLUS device-set config that sonographer uses.

    Attributes:
        path: the file read.
        transforms: ``(From, To) -> 4 x 4`` matrices in PLUS units (mm; the Image frame in pixels).
        reconstruction: the ``VolumeReconstruction`` element, or None where the file has none.
    """

    path: Path
    transforms: dict[tuple[str, str], np.ndarray]
    reconstruction: VolumeReconstructionSettings | None

    def transform(self, from_frame: str, to_frame: str) -> np.ndarray:
        """``FromToTo`` matrix (PLUS units), inverting a stored ``ToToFrom`` where needed."""
        if (from_frame, to_frame) in self.transforms:
            return self.transforms[(from_frame, to_frame)].copy()
        if (to_frame, from_frame) in self.transforms:
            return np.linalg.inv(self.transforms[(to_frame, from_frame)])
        known = ", ".join(f"{a}To{b}" for a, b in self.transforms) or "none"
        raise ConfigError(f"{self.path}: no {from_frame}To{to_frame} transform in CoordinateDefinitions "
                          f"(known: {known})")


def _numbers(path: Path, element: ET.Element, name: str, count: int, kind=float) -> np.ndarray | None:
    text = element.get(name)
    if text is None:
        return None
    try:
        values = [kind(float(v)) if kind is int else kind(v) for v in text.split()]
    except ValueError:
        raise ConfigError(f"{path}: {element.tag} attribute {name}={text!r} is not {count} numbers") from None
    if len(values) != count or not np.all(np.isfinite(values)):
        raise ConfigError(f"{path}: {element.tag} attribute {name}={text!r} must be {count} finite numbers")
    return np.asarray(values, dtype=float if kind is float else int)


def _choice(path: Path, element: ET.Element, name: str, choices: dict[str, str], default: str) -> str:
    text = element.get(name)
    if text is None:
        return default
    if text.upper() not in choices:
        raise ConfigError(f"{path}: {element.tag} attribute {name}={text!r}; use one of {', '.join(choices)}")
    return choices[text.upper()]


def _hole_filling(path: Path, element: ET.Element) -> list[HoleFillingElement]:
    container = element.find("HoleFilling")
    if container is None:
        raise ConfigError(f"{path}: VolumeReconstruction has FillHoles=\"ON\" but no HoleFilling element")
    elements = []
    for index, item in enumerate(container.findall("HoleFillingElement")):
        kind = (item.get("Type") or "").upper()
        if kind not in HOLE_FILLING_TYPES:
            raise ConfigError(f"{path}: HoleFillingElement[{index}] Type={item.get('Type')!r}; use one of "
                              f"{', '.join(HOLE_FILLING_TYPES)}")

        def number(name: str, cast, required: bool, default):
            text = item.get(name)
            if text is None:
                if required:
                    raise ConfigError(f"{path}: HoleFillingElement[{index}] ({kind}) needs a {name} attribute")
                return default
            try:
                return cast(text)
            except ValueError:
                raise ConfigError(f"{path}: HoleFillingElement[{index}] {name}={text!r} is not a number") from None

        if kind == "STICK":
            elements.append(HoleFillingElement(
                type=kind, stick_length_limit=number("StickLengthLimit", int, True, 9),
                number_of_sticks=number("NumberOfSticksToUse", int, True, 1)))
        else:
            size = number("Size", int, True, 3)
            if size < 1 or size % 2 == 0:
                raise ConfigError(f"{path}: HoleFillingElement[{index}] Size={size} must be a positive odd number")
            elements.append(HoleFillingElement(
                type=kind, size=size, min_known_ratio=number("MinimumKnownVoxelsRatio", float, True, 0.0),
                stdev=number("Stdev", float, kind.startswith("GAUSSIAN"), 1.0)))
    if not elements:
        raise ConfigError(f"{path}: HoleFilling element has no HoleFillingElement children")
    return elements


def read_plus_config(path: str | Path) -> PlusDeviceSet:
    """Reads a PLUS device-set XML file (see the module docstring)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except ET.ParseError as error:
        raise ConfigError(f"{path}: not valid XML ({error})") from None
    except OSError as error:
        raise ConfigError(f"{path}: cannot read ({error.strerror})") from None
    transforms: dict[tuple[str, str], np.ndarray] = {}
    for index, element in enumerate(root.iter("Transform")):
        source, target = element.get("From"), element.get("To")
        if not source or not target:
            raise ConfigError(f"{path}: Transform[{index}] needs From and To attributes")
        matrix = _numbers(path, element, "Matrix", 16)
        if matrix is None:
            raise ConfigError(f"{path}: Transform {source}To{target} has no Matrix attribute")
        matrix = matrix.reshape(4, 4)
        if abs(np.linalg.det(matrix[:3, :3])) < 1e-12:
            raise ConfigError(f"{path}: Transform {source}To{target} is singular")
        transforms[(source, target)] = matrix
    recon_element = root.find(".//VolumeReconstruction")
    reconstruction = None
    if recon_element is not None:
        spacing = _numbers(path, recon_element, "OutputSpacing", 3)
        if spacing is None:
            raise ConfigError(f"{path}: VolumeReconstruction needs an OutputSpacing attribute (mm)")
        if np.any(spacing <= 0):
            raise ConfigError(f"{path}: VolumeReconstruction OutputSpacing {spacing} must be positive")
        fill = (recon_element.get("FillHoles") or "OFF").upper()
        if fill not in ("ON", "OFF"):
            raise ConfigError(f"{path}: VolumeReconstruction FillHoles={fill!r}; use ON or OFF")
        fan = _numbers(path, recon_element, "FanAnglesDeg", 2)
        if fan is None:
            fan = _numbers(path, recon_element, "FanAngles", 2)          # PLUS's deprecated name
        if (recon_element.get("EnableFanAnglesAutoDetect") or "").upper() == "TRUE":
            raise ConfigError(f"{path}: EnableFanAnglesAutoDetect is not supported; give FanAnglesDeg")
        fan_origin = _numbers(path, recon_element, "FanOriginPixel", 2)
        if fan_origin is None:
            fan_origin = _numbers(path, recon_element, "FanOrigin", 2)
        radius_start = _numbers(path, recon_element, "FanRadiusStartPixel", 1)
        radius_stop = _numbers(path, recon_element, "FanRadiusStopPixel", 1)
        if radius_stop is None:
            radius_stop = _numbers(path, recon_element, "FanDepth", 1)
        skip = recon_element.get("SkipInterval")
        rejection = _numbers(path, recon_element, "PixelRejectionThreshold", 1)
        reconstruction = VolumeReconstructionSettings(
            output_spacing_mm=spacing,
            clip_rectangle_origin_px=_numbers(path, recon_element, "ClipRectangleOrigin", 2, int),
            clip_rectangle_size_px=_numbers(path, recon_element, "ClipRectangleSize", 2, int),
            interpolation=_choice(path, recon_element, "Interpolation", INTERPOLATIONS, "linear"),
            compounding=_choice(path, recon_element, "CompoundingMode", COMPOUNDINGS, "mean"),
            fill_holes=fill == "ON",
            hole_filling=_hole_filling(path, recon_element) if fill == "ON" else [],
            output_origin_mm=_numbers(path, recon_element, "OutputOrigin", 3),
            output_extent=_numbers(path, recon_element, "OutputExtent", 6, int),
            image_frame=recon_element.get("ImageCoordinateFrame") or "Image",
            reference_frame=recon_element.get("ReferenceCoordinateFrame") or "Reference",
            skip_interval=max(1, int(skip)) if skip and skip.strip().lstrip("-").isdigit() else 1,
            pixel_rejection_threshold=None if rejection is None else float(rejection[0]),
            fan_angles_deg=fan, fan_origin_px=np.zeros(2) if fan_origin is None else fan_origin,
            fan_radius_start_px=0.0 if radius_start is None else float(radius_start[0]),
            fan_radius_stop_px=500.0 if radius_stop is None else float(radius_stop[0]),
        )
    return PlusDeviceSet(path=path, transforms=transforms, reconstruction=reconstruction)


def _text(values) -> str:
    from sonographer.tracked.fileio import format_numbers

    return format_numbers(values)


def write_plus_config(path: str | Path, transforms: dict[tuple[str, str], np.ndarray] | None = None,
                      reconstruction: VolumeReconstructionSettings | None = None,
                      inputs: tuple[str | Path, ...] = ()) -> Path:
    """Writes a PLUS device-set XML with ``CoordinateDefinitions`` and a ``VolumeReconstruction`` element.

    ``transforms`` map ``(From, To)`` to 4 x 4 matrices in PLUS units (mm; Image in pixels).  The file
    reads back with :func:`read_plus_config` and is the format PLUS's VolumeReconstructor takes, so
    PLUS can reconstruct sonographer's recordings with the same settings.  Written atomically.
    """
    from sonographer.reporting import atomic_write_bytes, check_output_path

    path = check_output_path(path, inputs)
    root = ET.Element("PlusConfiguration", version="2.1")
    definitions = ET.SubElement(root, "CoordinateDefinitions")
    for (source, target), matrix in (transforms or {}).items():
        ET.SubElement(definitions, "Transform", From=source, To=target, Matrix=_text(np.asarray(matrix).reshape(16)))
    if reconstruction is not None:
        r = reconstruction
        attributes = {
            "ImageCoordinateFrame": r.image_frame, "ReferenceCoordinateFrame": r.reference_frame,
            "OutputSpacing": _text(r.output_spacing_mm),
            "Interpolation": {v: k for k, v in INTERPOLATIONS.items()}[r.interpolation],
            "CompoundingMode": {v: k for k, v in COMPOUNDINGS.items()}[r.compounding],
            "Optimization": "FULL", "NumberOfThreads": "1", "FillHoles": "ON" if r.fill_holes else "OFF",
        }
        if r.clip_rectangle_origin_px is not None and r.clip_rectangle_size_px is not None:
            attributes["ClipRectangleOrigin"] = _text(r.clip_rectangle_origin_px)
            attributes["ClipRectangleSize"] = _text(r.clip_rectangle_size_px)
        if r.output_origin_mm is not None and r.output_extent is not None:
            attributes["OutputOrigin"] = _text(r.output_origin_mm)
            attributes["OutputExtent"] = _text(r.output_extent)
        if r.skip_interval != 1:
            attributes["SkipInterval"] = str(int(r.skip_interval))
        if r.pixel_rejection_threshold is not None:
            attributes["PixelRejectionThreshold"] = _text([r.pixel_rejection_threshold])
        if r.fan_angles_deg is not None:
            attributes.update({"FanAnglesDeg": _text(r.fan_angles_deg), "FanOriginPixel": _text(r.fan_origin_px),
                               "FanRadiusStartPixel": _text([r.fan_radius_start_px]),
                               "FanRadiusStopPixel": _text([r.fan_radius_stop_px])})
        element = ET.SubElement(root, "VolumeReconstruction", attributes)
        if r.fill_holes:
            holes = ET.SubElement(element, "HoleFilling")
            for item in r.hole_filling:
                if item.type == "STICK":
                    ET.SubElement(holes, "HoleFillingElement", Type="STICK",
                                  StickLengthLimit=str(item.stick_length_limit),
                                  NumberOfSticksToUse=str(item.number_of_sticks))
                else:
                    extra = {"Stdev": _text([item.stdev])} if item.type.startswith("GAUSSIAN") else {}
                    ET.SubElement(holes, "HoleFillingElement", Type=item.type, Size=str(item.size),
                                  MinimumKnownVoxelsRatio=_text([item.min_known_ratio]), **extra)
    ET.indent(root)
    return atomic_write_bytes(path, ET.tostring(root, encoding="utf-8", xml_declaration=False) + b"\n")


def plus_settings(config: CompoundingConfig, image_frame: str = "Image",
                  reference_frame: str = "Reference") -> VolumeReconstructionSettings:
    """The PLUS ``VolumeReconstruction`` settings (mm, pixels) equivalent to ``config``."""
    grid_origin = grid_extent = None
    if config.output_origin_m is not None:
        grid_origin = np.asarray(config.output_origin_m) * 1000.0
        grid_extent = np.array([0, config.output_size[0] - 1, 0, config.output_size[1] - 1,
                                0, config.output_size[2] - 1])
    return VolumeReconstructionSettings(
        output_spacing_mm=np.asarray(config.spacing_m) * 1000.0,
        clip_rectangle_origin_px=None if config.clip_origin_px is None else np.asarray(config.clip_origin_px),
        clip_rectangle_size_px=None if config.clip_size_px is None else np.asarray(config.clip_size_px),
        interpolation=config.interpolation, compounding=config.compounding,
        fill_holes=bool(config.hole_filling), hole_filling=list(config.hole_filling),
        output_origin_mm=grid_origin, output_extent=grid_extent, image_frame=image_frame,
        reference_frame=reference_frame, skip_interval=config.skip_interval,
        pixel_rejection_threshold=config.pixel_rejection_threshold,
        fan_angles_deg=None if config.fan_angles_deg is None else np.asarray(config.fan_angles_deg),
        fan_origin_px=np.asarray(config.fan_origin_px), fan_radius_start_px=config.fan_radius_start_px,
        fan_radius_stop_px=config.fan_radius_stop_px)


def config_from_plus(device_set: PlusDeviceSet | str, **overrides: Any) -> CompoundingConfig:
    """A :class:`CompoundingConfig` from a PLUS config's VolumeReconstruction element (mm -> m).

    ``overrides`` replace single fields (e.g. ``interpolation="nearest"``).
    """
    if not isinstance(device_set, PlusDeviceSet):
        device_set = read_plus_config(device_set)
    settings = device_set.reconstruction
    if settings is None:
        raise ConfigError(f"{device_set.path}: no VolumeReconstruction element")
    origin = settings.clip_rectangle_origin_px
    size = settings.clip_rectangle_size_px
    clip = origin is not None and size is not None and np.all(size > 0)
    grid_origin = settings.output_origin_mm
    grid_size = None
    if grid_origin is not None and settings.output_extent is not None:
        extent = settings.output_extent
        grid_origin = grid_origin + extent[0::2] * settings.output_spacing_mm
        grid_size = tuple(int(v) for v in extent[1::2] - extent[0::2] + 1)
    else:
        grid_origin = None
    config = CompoundingConfig(
        spacing_m=tuple(float(v) / 1000.0 for v in settings.output_spacing_mm),
        interpolation=settings.interpolation, compounding=settings.compounding,
        clip_origin_px=tuple(int(v) for v in origin) if clip else None,
        clip_size_px=tuple(int(v) for v in size) if clip else None,
        hole_filling=tuple(settings.hole_filling) if settings.fill_holes else (),
        output_origin_m=None if grid_origin is None else tuple(float(v) / 1000.0 for v in grid_origin),
        output_size=grid_size, skip_interval=settings.skip_interval,
        pixel_rejection_threshold=settings.pixel_rejection_threshold,
        fan_angles_deg=None if settings.fan_angles_deg is None else tuple(float(a) for a in settings.fan_angles_deg),
        fan_origin_px=tuple(float(v) for v in settings.fan_origin_px),
        fan_radius_start_px=float(settings.fan_radius_start_px),
        fan_radius_stop_px=float(settings.fan_radius_stop_px))
    return replace(config, **overrides) if overrides else config
