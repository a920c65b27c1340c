"""Meshcat set-up shared by the simulation commands (``press``, ``scan``): live view and HTML replay."""

from __future__ import annotations

import sys
from typing import Any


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


def write_html_replay(prog: str, meshcat, html_path: str | None, report: dict[str, Any]) -> None:
    """Stops the recording and writes it as one HTML page (``StaticHtml``); notes the path in ``report``."""
    if meshcat is None or not html_path:
        return
    from sonographer.reporting import atomic_write_bytes

    meshcat.StopRecording()
    meshcat.PublishRecording()
    atomic_write_bytes(html_path, meshcat.StaticHtml().encode())
    report["html"] = str(html_path)
    print(f"{prog}: wrote replay {html_path}", file=sys.stderr)
