"""ament_python package pneumatic_arc: the ROS-free core, plant_sim and the rclpy nodes."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pneumatic_arc'

setup(
    name=PACKAGE,
    version='0.5.0',
    packages=find_packages(include=['pneumatic_arc', 'pneumatic_arc.*', 'plant_sim', 'plant_sim.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/scenarios', glob('config/scenarios/*.yaml')),
        (f'share/{PACKAGE}/config/scenarios/family', glob('config/scenarios/family/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='pneumatic_arc developers',
    maintainer_email='dev@pneumatic-arc.invalid',
    description='Adaptive robust pressure control with a Kalman filter for a pneumatic chamber.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pneumatic-arc = pneumatic_arc.cli:main',
            'plant_node = pneumatic_arc.nodes.plant_node:main',
            'kalman_node = pneumatic_arc.nodes.kalman_node:main',
            'trajectory_node = pneumatic_arc.nodes.trajectory_node:main',
            'open_loop_node = pneumatic_arc.nodes.open_loop_node:main',
            'motion_arc_node = pneumatic_arc.nodes.motion_node:main_arc',
            'motion_pid_node = pneumatic_arc.nodes.motion_node:main_pid',
            'arc_node = pneumatic_arc.nodes.arc_node:main',
            'pid_node = pneumatic_arc.nodes.pid_node:main',
            'recorder_node = pneumatic_arc.nodes.recorder_node:main',
            'composed_session = pneumatic_arc.nodes.composed:main',
        ],
        # the bridge's rig backends (backend:=NAME); a package of your own adds its backend to this group
        'pneumatic_arc.rig_backends': [
            'sim = pneumatic_arc.rig.bridge.sim:SimBackend',
            'udp = pneumatic_arc.rig.bridge.udp:UdpBackend',
        ],
    },
)
