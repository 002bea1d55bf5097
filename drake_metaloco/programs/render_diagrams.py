"""Renders the system diagram of every scenario to `diagrams/<scenario>.svg`.

    python -m drake_metaloco.render_diagrams [--out diagrams]

Each diagram holds the scenario's own controller (the one `simulate` runs by default).

Needs Graphviz's `dot` (e.g. `apt-get install graphviz`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pydot

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.programs.artifacts import (
    OutputError,
    atomic_write_file,
    check_output_file,
    check_output_folder,
    interrupted,
)
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import check_outputs, output_path
from drake_metaloco.programs.simulate import scenario_controller
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario, scenario_names


def render_scenario_svg(scenario_name: str, controller: str | None = None) -> bytes:
    """The SVG of a scenario's diagram (with `controller`, default the scenario's own),
    from Drake's `GetGraphvizString`."""
    scenario = load_scenario(scenario_name)
    robot = robot_description(scenario.robot)
    controller = controller or scenario_controller(scenario)
    systems = MakeScenarioDiagram(
        scenario, make_controller(controller, robot=robot), name=scenario_name
    )
    graphviz = systems.diagram.GetGraphvizString(max_depth=1)
    (graph,) = pydot.graph_from_dot_data(graphviz)
    return graph.create_svg()


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(module=__name__, description=__doc__)
    parser.add_argument(
        "--out",
        type=output_path,
        default=Path("diagrams"),
        help="where the SVGs go (default diagrams/)",
    )
    args = parser.parse_args(argv)
    try:
        check_outputs(parser, args)
        check_output_folder(args.out)
        check_output_file(args.out / f"{scenario_names()[0]}.svg", "--out")  # before any work
        for name in scenario_names():
            path = args.out / f"{name}.svg"
            svg = render_scenario_svg(name)
            atomic_write_file(path, lambda temporary, svg=svg: temporary.write_bytes(svg))
            print(f"wrote {path}")
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return interrupted(f"the diagrams written so far in {args.out} are whole")
    return 0


if __name__ == "__main__":
    sys.exit(main())
