"""ament_python packaging for suspension_fatigue (see package.xml for the ROS metadata)."""
from glob import glob

from setuptools import Extension, find_packages, setup

package_name = 'suspension_fatigue'

# Node executables: `ros2 run suspension_fatigue <name>` finds them in lib/<package>/.
# Node name = executable name (ros2/demos convention).
NODES = {
    'road_profile': 'suspension_sim.nodes.road_profile:main',
    'vehicle_sim': 'suspension_sim.nodes.vehicle_sim:main',
    'mount_force': 'suspension_sim.nodes.mount_force:main',
    'fatigue': 'fatigue_node.nodes.fatigue:main',
    'recorder': 'msg_tools.nodes.recorder:main',
    'replay': 'msg_tools.nodes.replay:main',
}

# Compiled kernels (rainflow, stress, Welch; the modal FOH recurrence): plain C on the buffer protocol, no numpy
# headers. optional=True: without a C compiler the install still succeeds and fatigue_node
# falls back to its numpy implementations (same cycles, slower). -O3: vectorised loops;
# -ffp-contract=off: no fused multiply-adds but the explicit fma() calls, so results do not
# depend on what the compiler chose to fuse; -fno-math-errno: sqrt vectorises (errno unused).
KERNELS = Extension('fatigue_node._kernels', ['fatigue_node/_kernels.c'],
                    extra_compile_args=['-O3', '-ffp-contract=off', '-fno-math-errno'],
                    optional=True)
# The native streaming Welch worker (fatigue_node/spectral.py; a pthread per estimator).
WELCH = Extension('fatigue_node._welch', ['fatigue_node/_welch.c'],
                  extra_compile_args=['-O3', '-ffp-contract=off', '-fno-math-errno'],
                  optional=True)
LTI_KERNELS = Extension('suspension_sim._lti_kernels', ['suspension_sim/_lti_kernels.c'],
                        extra_compile_args=['-O3', '-ffp-contract=off'], optional=True)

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
    ext_modules=[KERNELS, WELCH, LTI_KERNELS],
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
