"""``sonographer diagram --out diagram.png``: draws the station Diagram (Graphviz ``dot``)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path


def register(subparsers) -> None:
    """Adds ``sonographer diagram``."""
    parser = subparsers.add_parser("diagram", help="draw the station Diagram as PNG/SVG/PDF (needs Graphviz dot)")
    parser.add_argument("--scenario", default="default", help="built-in scenario name or YAML path")
    parser.add_argument("--out", default="diagram.png",
                        help="output file; .png, .svg, .pdf, or .dot for the Graphviz source (default diagram.png)")
    parser.add_argument("--depth", type=int, default=1,
                        help="how many levels of subdiagrams to expand (default 1)")
    parser.add_argument("--with-command", action="store_true",
                        help="draw the press scenario (probe command source + station) instead of the station alone")
    parser.add_argument("--report", default=None, help="write a JSON report (path, format, systems)")
    parser.set_defaults(func=run_diagram_command)


def run_diagram_command(args) -> int:
    """Handler of ``sonographer diagram``."""
    from sonographer.errors import SonographerError
    from sonographer.reporting import atomic_write_bytes, check_output_path, write_json_report
    from sonographer.scenario import load_scenario, resolve_scenario_path

    out = Path(args.out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg", "pdf", "dot"):
        raise SonographerError(f"--out {out}: unknown format {out.suffix!r}; use .png, .svg, .pdf or .dot")
    if args.depth < 0:
        raise SonographerError(f"--depth {args.depth} must be >= 0")
    scenario_path = resolve_scenario_path(args.scenario)
    check_output_path(out, [scenario_path])
    if args.report:
        check_output_path(args.report, [scenario_path, out])
    scenario = load_scenario(scenario_path)

    from pydrake.systems.framework import DiagramBuilder

    from sonographer.diagrams.station import MakeAcquisitionStation

    station = MakeAcquisitionStation(scenario)
    diagram = station
    if args.with_command:
        import numpy as np

        from sonographer.systems.probe_command import ProbeCommandSource, make_press_plan

        builder = DiagramBuilder()
        builder.AddNamedSystem("station", station)
        source = builder.AddNamedSystem("probe_command", ProbeCommandSource(make_press_plan(np.eye(4), 5.0, 1.0)))
        builder.Connect(source.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
        builder.Connect(source.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))
        diagram = builder.Build()
        diagram.set_name("press")
    dot_text = diagram.GetGraphvizString(max_depth=args.depth)
    if fmt == "dot":
        atomic_write_bytes(out, dot_text.encode())
    else:
        dot = shutil.which("dot")
        if dot is None:
            raise SonographerError("Graphviz 'dot' not found; install it (apt-get install -y graphviz) "
                                   "or use --out diagram.dot")
        proc = subprocess.run([dot, f"-T{fmt}"], input=dot_text.encode(), capture_output=True, check=False)
        if proc.returncode != 0 or not proc.stdout:
            message = proc.stderr.decode(errors="replace").strip().splitlines()
            raise SonographerError(f"dot failed: {message[0] if message else 'no output'}")
        atomic_write_bytes(out, proc.stdout)
    systems = [s.get_name() for s in station.GetSystems()]
    print(f"diagram: wrote {out} ({len(systems)} systems in the station)", file=sys.stderr)
    if args.report:
        write_json_report(args.report, {"out": str(out), "format": fmt, "scenario": str(scenario_path),
                                        "station_systems": systems,
                                        "input_ports": [station.get_input_port(i).get_name()
                                                        for i in range(station.num_input_ports())],
                                        "output_ports": [station.get_output_port(i).get_name()
                                                         for i in range(station.num_output_ports())]})
    return 0
