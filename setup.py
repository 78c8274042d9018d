"""ament_python / pip package definition for cog_ros."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'cog_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    description='3D scene understanding (COG cuboids, room layout, scene flow) for ROS 2',
    packages=find_packages(include=['cog_ros', 'cog_ros.*', 'msg_adapters', 'msg_adapters.*']),
    package_data={'cog_ros': ['py.typed'], 'msg_adapters': ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/bags', glob('bags/*.mcap') + glob('bags/*.md')),
        (
            'share/' + PACKAGE + '/models',
            glob('models/*.npz') + glob('models/*.json') + glob('models/*.md'),
        ),
        (
            'share/' + PACKAGE + '/models/latent_surfaces',
            glob('models/latent_surfaces/*.npz') + glob('models/latent_surfaces/*.json'),
        ),
    ],
    python_requires='>=3.11',
    zip_safe=False,
    entry_points={
        'console_scripts': [
            'scene_flow_node = cog_ros.nodes.scene_flow_node:main',
            'layout_node = cog_ros.nodes.layout_node:main',
            'cog_detector = cog_ros.nodes.cog_detector:main',
            'cog-ros = cog_ros.tools.cli:main',
        ],
    },
)
