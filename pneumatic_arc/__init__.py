"""pneumatic_arc: adaptive robust pressure control of a pneumatic chamber (Cao, Zhu, Tao, Yao).

The ROS-free core lives here (``control``, ``estimation``, ``experiment``, ``evaluation``);
``nodes`` is the only subpackage that imports rclpy.
"""

__version__ = '0.5.0'

from plant_sim.compile_cache import configure as _configure_compile_cache

_configure_compile_cache()
