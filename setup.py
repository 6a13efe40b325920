"""ament_python packaging for suspension_fatigue (see package.xml for the ROS metadata)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'suspension_fatigue'

# Node executables: `ros2 run suspension_fatigue <name>` finds them in lib/<package>/.
# Node name = executable name (ros2/demos convention). The one list: the graph runner and the
# tests read it back from the installed entry points (suspension_fatigue/executables.py).
NODES = {
    'road_profile': 'suspension_sim.nodes.road_profile:main',
    'vehicle_sim': 'suspension_sim.nodes.vehicle_sim:main',
    'mount_force': 'suspension_sim.nodes.mount_force:main',
    'fatigue': 'fatigue_node.nodes.fatigue:main',
    'recorder': 'msg_tools.nodes.recorder:main',
    'replay': 'msg_tools.nodes.replay:main',
    'imu_motion': 'suspension_sim.nodes.imu_motion:main',
    'scene_markers': 'suspension_fatigue.nodes.scene_markers:main',
}

# No compiled extensions: numpy/scipy are the implementation (docs/performance.md says what a
# kernel would have to buy to come back).

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['tests', 'tests.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='suspension_fatigue maintainers',
    maintainer_email='maintainers@suspension-fatigue.invalid',
    description='Fatigue life of vehicle-mounted components from road to rainflow, on ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    package_data={'suspension_fatigue': ['data/*'], 'fatigue_node': ['data/*']},
    entry_points={
        'console_scripts': [
            'suspension-fatigue = suspension_fatigue.cli:main',
        ] + [f'{name} = {target}' for name, target in NODES.items()],
    },
)
