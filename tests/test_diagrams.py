"""Every scenario's diagram renders, and the shipped SVGs are what the command writes now."""

import contextlib
import io
from pathlib import Path

import pytest

from drake_metaloco.programs.render_diagrams import main, render_scenario_svg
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


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> tuple[Path, list[str]]:
    """What `python -m drake_metaloco.render_diagrams --out DIR` writes, and its lines."""
    out = tmp_path_factory.mktemp("diagrams")
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        assert main(["--out", str(out)]) == 0
    return out, said.getvalue().splitlines()


@pytest.mark.needs_tool("graphviz")
def test_render_diagrams_writes_every_scenarios_svg_and_names_each(rendered):
    out, said = rendered
    assert said == [f"wrote {out / name}.svg" for name in scenario_names()]
    assert sorted(p.stem for p in out.iterdir()) == sorted(scenario_names())


@pytest.mark.needs_tool("graphviz")
@pytest.mark.parametrize("name", sorted(scenario_names()))
def test_the_shipped_svg_is_what_render_diagrams_draws_now(name, rendered):
    out, _ = rendered
    shipped = (DIAGRAMS / f"{name}.svg").read_text()
    assert _graph_content((out / f"{name}.svg").read_text()) == _graph_content(shipped), (
        f"diagrams/{name}.svg is out of date: python -m drake_metaloco.render_diagrams"
    )
