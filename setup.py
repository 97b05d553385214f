"""ament_python package definition for segment_lift_ros."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'segment_lift_ros'

# One executable per node (``ros2 run segment_lift_ros <exe>``) plus the suite tools.
NODE_EXECUTABLES = {
    'plant': 'segment_lift_ros.nodes.plant:main',
    'displacement_filter': 'segment_lift_ros.nodes.displacement_filter:main',
    'identifier': 'segment_lift_ros.nodes.identifier:main',
    'smc_controller': 'segment_lift_ros.nodes.smc_controller:main',
    'synchroniser': 'segment_lift_ros.nodes.synchroniser:main',
    'lift_manager': 'segment_lift_ros.nodes.lift_manager:main',
    'recorder': 'segment_lift_ros.nodes.recorder:main',
    'orchestrator': 'segment_lift_ros.tools.orchestrator:main',
}
TOOLS = {
    'segment-lift': 'segment_lift_ros.tools.cli:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + PACKAGE + '/config/tuned', glob('config/tuned/*.yaml')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'ruckig', 'rosbags', 'mcap',
                      'mcap-ros2-support', 'matplotlib', 'numba'],
    zip_safe=True,
    maintainer='segment_lift_ros maintainers',
    maintainer_email='segment-lift-ros@tbm-erector.org',
    description='Synchronised dual-cylinder hydraulic segment lift (ROS 2 node suite).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in
                            {**NODE_EXECUTABLES, **TOOLS}.items()],
    },
)
