"""ROS-free simulation of the seed's rig (Fig. 1): two valves, two tubes, a rodless cylinder.

One module per physical component; :mod:`plant_sim.plant` assembles them into one ODE and
integrates it on a fine fixed step. Nothing here imports rclpy.
"""

from plant_sim.params import PlantParams
from plant_sim.plant import Plant, PlantMeasurement, PlantTruth

__all__ = ['Plant', 'PlantMeasurement', 'PlantParams', 'PlantTruth']
