"""The SpotMicro plant."""

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_metaloco.blocks.plant import AddSpotMicro


def test_plant_gives_every_geometry_the_ground_friction():
    builder = DiagramBuilder()
    plant, scene_graph, _ = AddSpotMicro(builder, ground_friction=0.3)
    assert isinstance(plant, MultibodyPlant)
    inspector = scene_graph.model_inspector()
    from pydrake.geometry import Role

    frictions = {
        inspector.GetProximityProperties(g)
        .GetProperty("material", "coulomb_friction")
        .dynamic_friction()
        for g in inspector.GetAllGeometryIds(Role.kProximity)
    }
    assert frictions == {0.3}
