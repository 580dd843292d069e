"""ROS-free simulation of the seed's rig (Fig. 1): two valves, two tubes, a rodless cylinder.

One module per physical component; :mod:`plant_sim.rig_model` assembles them into one ODE,
:mod:`plant_sim.integrators` integrates it, :mod:`plant_sim.plant` is the rig. Nothing here
imports rclpy.
"""

from plant_sim.compile_cache import configure as _configure_compile_cache

_configure_compile_cache()

from plant_sim.params import PlantParams  # noqa: E402
from plant_sim.plant import Plant, PlantMeasurement, PlantTruth  # noqa: E402

__all__ = ['Plant', 'PlantMeasurement', 'PlantParams', 'PlantTruth']
