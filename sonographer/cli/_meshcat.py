"""Meshcat set-up shared by the simulation commands (``press``, ``scan``): live view and HTML replay."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np


def start_meshcat(prog: str, live: bool, html_path: str | None, publish_period_s: float):
    """Returns a localhost Meshcat when ``live`` or ``html_path`` asks for one, else None.

    With ``html_path`` it starts a recording at one frame per ``publish_period_s`` seconds, so that
    :func:`write_html_replay` can write a self-contained replay after the run.
    """
    if not (live or html_path):
        return None
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    if live:
        print(f"{prog}: Meshcat at {meshcat.web_url()}", file=sys.stderr)
    if html_path:
        meshcat.StartRecording(frames_per_second=1.0 / publish_period_s,
                               set_visualizations_while_recording=bool(live))
    return meshcat


def phantom_camera_pose(X_WPh: np.ndarray, box_size_m, probe_height_m: float = 0.10,
                        fov_deg: float = 75.0, margin: float = 1.3) -> tuple[np.ndarray, np.ndarray]:
    """A view that frames the phantom and the probe above it: ``(p_WC, p_WT)``, camera and target in W, m.

    The target T is the middle of the box from the phantom's bottom to ``probe_height_m`` above its top
    face (Ph's origin); the camera looks at T from the phantom's far side (away from the robot, along
    +x_Ph), to its side and from above, at the distance where that box, enlarged by ``margin``, fills
    the vertical field of view ``fov_deg`` (Meshcat's default camera).

    Args:
        X_WPh: (4, 4) phantom pose in W (Ph at the centre of the top surface).
        box_size_m: (3,) phantom block size, m.
    """
    size = np.asarray(box_size_m, dtype=float)
    X_WPh = np.asarray(X_WPh, dtype=float)
    p_PhT = np.array([0.0, 0.0, 0.5 * (probe_height_m - size[2])])
    p_WT = X_WPh[:3, :3] @ p_PhT + X_WPh[:3, 3]
    extent = float(np.linalg.norm([size[0], size[1], size[2] + probe_height_m]))
    distance = margin * 0.5 * extent / math.tan(math.radians(fov_deg) / 2)
    direction_Ph = np.array([1.0, -0.8, 0.9])
    direction_W = X_WPh[:3, :3] @ (direction_Ph / np.linalg.norm(direction_Ph))
    return p_WT + distance * direction_W, p_WT


def frame_phantom(meshcat, X_WPh: np.ndarray, box_size_m) -> None:
    """Points Meshcat's camera at the phantom and the probe (:func:`phantom_camera_pose`), for the live
    view and the HTML replay."""
    p_WC, p_WT = phantom_camera_pose(X_WPh, box_size_m)
    meshcat.SetCameraPose(p_WC, p_WT)


def write_html_replay(prog: str, meshcat, html_path: str | None, report: dict[str, Any],
                      announce: bool = True) -> Path | None:
    """Stops the recording and writes it as one HTML page (``StaticHtml``); notes the path in ``report``.

    Returns the page's path (None when there is no recording to write); ``announce`` prints it.
    """
    if meshcat is None or not html_path:
        return None
    from sonographer.reporting import atomic_write_bytes

    meshcat.StopRecording()
    meshcat.PublishRecording()
    atomic_write_bytes(html_path, meshcat.StaticHtml().encode())
    report["html"] = str(html_path)
    if announce:
        print(f"{prog}: wrote replay {html_path}", file=sys.stderr)
    return Path(html_path)
