from glob import glob

from setuptools import find_packages, setup

package_name = 'bpo_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['robots/*/*.urdf', 'robots/*/*.yaml', 'data/*.ply']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/config/sros2', glob('config/sros2/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='bpo_ros maintainers',
    maintainer_email='maintainers@bpo-ros.dev',
    description='Base placement optimisation for coverage mobile manipulation tasks.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'build_reachability_map = bpo_ros.cli.build_reachability_map:main',
            'plan = bpo_ros.cli.plan:main',
            'planner_node = bpo_ros.nodes.planner:main',
            'execution_node = bpo_ros.nodes.execution:main',
            'sim_robot = bpo_ros.nodes.sim_robot:main',
        ],
    },
)
