"""``sonographer diagram --out diagram.png``: draws the station Diagram, or with ``--acquisition`` the whole
acquisition loop (station with the image synthesizer, sweep recorder, coarse planner, reward, fine-search
supervisor, ...), from its Graphviz source (``GetGraphvizString``), rendered by Graphviz ``dot``.

An ``--out`` ending in ``.dot`` writes the source itself; so does any ``--out`` when ``dot`` is not
installed (the source is then written next to it with the ``.dot`` suffix, and the command says so).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

FULL_DEPTH = 16
"""``--depth`` of ``--acquisition`` by default: every nested Diagram expanded down to its LeafSystems."""


def register(subparsers) -> None:
    """Adds ``sonographer diagram``."""
    parser = subparsers.add_parser("diagram", help="draw the station or acquisition Diagram as PNG/SVG/PDF or dot")
    parser.add_argument("--scenario", default="default", help="built-in scenario name or YAML path")
    parser.add_argument("--out", default="diagram.png",
                        help="output file; .png, .svg, .pdf, or .dot for the Graphviz source (default diagram.png)")
    parser.add_argument("--depth", type=int, default=None,
                        help="how many levels of subdiagrams to expand (default 1; with --acquisition: all)")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--with-command", action="store_true",
                      help="draw the press scenario (probe command source + station) instead of the station alone")
    what.add_argument("--acquisition", action="store_true",
                      help="draw the whole acquisition Diagram of `sonographer scan` (station, image synthesizer, "
                           "sweep recorder, coarse planner, reward, fine-search supervisor)")
    parser.add_argument("--model", default=None, metavar="CKPT",
                        help="with --acquisition: the reward checkpoint the Diagram is built with (default: the "
                             "shipped model of the scenario's anatomy)")
    parser.add_argument("--report", default=None, help="write a JSON report (path, format, systems)")
    parser.set_defaults(func=run_diagram_command)


def leaf_system_names(diagram) -> list[str]:
    """Names of every LeafSystem in ``diagram``, nested Diagrams included, depth first."""
    from pydrake.systems.framework import Diagram

    names = []
    for system in diagram.GetSystems():
        names += leaf_system_names(system) if isinstance(system, Diagram) else [system.get_name()]
    return names


def acquisition_diagram(scenario, scenario_path, model: str | None = None):
    """The acquisition Diagram of ``sonographer scan`` for ``scenario`` (built, not run), and the model path."""
    from sonographer.cli.scan import load_scorer
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.planning.scan_setup import match_live_image_size

    scorer, model_path = load_scorer(model, get_phantom(scenario.phantom.name).kind)
    match_live_image_size(scenario, scorer, scenario_path)
    diagram, _ = MakeAcquisitionDiagram(scenario, scorer)
    return diagram, model_path


def render(dot_text: str, out: Path) -> tuple[Path, str]:
    """Writes ``dot_text`` as ``out`` (rendered by ``dot`` for .png/.svg/.pdf); returns the path written and
    its format ("dot" when the source was written, also when ``dot`` is missing: then as ``out`` with
    the ``.dot`` suffix).

    Raises:
        SonographerError: ``dot`` failed.
    """
    from sonographer.errors import SonographerError
    from sonographer.reporting import atomic_write_bytes

    fmt = out.suffix.lower().lstrip(".")
    dot = shutil.which("dot") if fmt != "dot" else None
    if fmt == "dot" or dot is None:
        target = out.with_suffix(".dot")
        if fmt != "dot":
            print(f"diagram: Graphviz 'dot' not found (apt-get install -y graphviz to render {out.suffix}); "
                  f"writing the Graphviz source {target} instead", file=sys.stderr)
        return atomic_write_bytes(target, dot_text.encode()), "dot"
    proc = subprocess.run([dot, f"-T{fmt}"], input=dot_text.encode(), capture_output=True, check=False)
    if proc.returncode != 0 or not proc.stdout:
        message = proc.stderr.decode(errors="replace").strip().splitlines()
        raise SonographerError(f"dot failed: {message[0] if message else 'no output'}")
    return atomic_write_bytes(out, proc.stdout), fmt


def run_diagram_command(args) -> int:
    """Handler of ``sonographer diagram``."""
    from sonographer.errors import SonographerError
    from sonographer.reporting import check_output_path, write_json_report
    from sonographer.scenario import load_scenario, resolve_scenario_path

    out = Path(args.out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg", "pdf", "dot"):
        raise SonographerError(f"--out {out}: unknown format {out.suffix!r}; use .png, .svg, .pdf or .dot")
    depth = args.depth if args.depth is not None else (FULL_DEPTH if args.acquisition else 1)
    if depth < 0:
        raise SonographerError(f"--depth {depth} must be >= 0")
    if args.model and not args.acquisition:
        raise SonographerError("--model only applies to --acquisition")
    scenario_path = resolve_scenario_path(args.scenario)
    check_output_path(out, [scenario_path])
    check_output_path(out.with_suffix(".dot"), [scenario_path])
    if args.report:
        check_output_path(args.report, [scenario_path, out])
    scenario = load_scenario(scenario_path)

    from pydrake.systems.framework import DiagramBuilder

    from sonographer.diagrams.station import MakeAcquisitionStation

    inputs = {"scenario": str(scenario_path)}
    if args.acquisition:
        diagram, model_path = acquisition_diagram(scenario, scenario_path, args.model)
        station = diagram.GetSubsystemByName("station")
        inputs["model"] = str(model_path)
    else:
        station = MakeAcquisitionStation(scenario)
        diagram = station
    if args.with_command:
        import numpy as np

        from sonographer.planning.trajectories import make_press_plan
        from sonographer.systems.probe_command import ProbeCommandSource

        builder = DiagramBuilder()
        builder.AddNamedSystem("station", station)
        source = builder.AddNamedSystem("probe_command", ProbeCommandSource(make_press_plan(np.eye(4), 5.0, 1.0)))
        builder.Connect(source.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
        builder.Connect(source.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))
        diagram = builder.Build()
        diagram.set_name("press")
    written, written_fmt = render(diagram.GetGraphvizString(max_depth=depth), out)
    systems = [s.get_name() for s in station.GetSystems()]
    what = (f"{len(leaf_system_names(diagram))} leaf systems in the acquisition Diagram" if args.acquisition
            else f"{len(systems)} systems in the station")
    print(f"diagram: wrote {written} ({what})", file=sys.stderr)
    if args.report:
        report = {"out": str(written), "format": written_fmt, **inputs, "station_systems": systems,
                  "input_ports": [station.get_input_port(i).get_name() for i in range(station.num_input_ports())],
                  "output_ports": [station.get_output_port(i).get_name()
                                   for i in range(station.num_output_ports())]}
        if args.acquisition:
            report["systems"] = [s.get_name() for s in diagram.GetSystems()]
            report["leaf_systems"] = leaf_system_names(diagram)
        write_json_report(args.report, report)
    return 0
