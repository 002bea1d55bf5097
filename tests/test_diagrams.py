"""Every scenario's diagram renders, and the shipped SVGs are up to date."""

from pathlib import Path

import pytest

from drake_metaloco.programs.render_diagrams import render_scenario_svg
from drake_metaloco.scenario import scenario_names

DIAGRAMS = Path(__file__).parents[1] / "diagrams"


def test_every_scenario_has_a_rendered_diagram():
    assert sorted(p.stem for p in DIAGRAMS.glob("*.svg")) == sorted(scenario_names())


@pytest.mark.needs_tool("graphviz")
@pytest.mark.parametrize("name", ["default", "sequence"])
def test_diagram_shows_the_scenarios_blocks(name):
    svg = render_scenario_svg(name).decode()
    for block in ["plant", "joint_pd", "observation", "controller", "velocity_command"]:
        assert f"name={block}" in svg
    if name == "sequence":
        assert "name=push" in svg and "motor_fault_front_right_hip_pitch" in svg


def _graph_content(svg: str) -> tuple[list[str], int]:
    """The block and port names an SVG draws and its number of connections, in no
    particular order (Graphviz's node and edge ids depend on what ran before)."""
    import re

    return sorted(re.findall(r"<text[^>]*>([^<]*)</text>", svg)), svg.count('class="edge"')


@pytest.mark.needs_tool("graphviz")
@pytest.mark.parametrize("name", sorted(scenario_names()))
def test_the_shipped_svg_is_what_render_diagrams_draws_now(name):
    shipped = (DIAGRAMS / f"{name}.svg").read_text()
    assert _graph_content(render_scenario_svg(name).decode()) == _graph_content(shipped), (
        f"diagrams/{name}.svg is out of date: python -m drake_metaloco.render_diagrams"
    )
