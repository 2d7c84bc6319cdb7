from glob import glob

from setuptools import find_packages, setup

package_name = 'needle_force_estimator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        # the estimator's stages and their parameters, for every node's /** check (needle_common)
        ('share/ament_index/resource_index/needle_parameter_stages',
         ['resource/needle_parameter_stages/' + package_name]),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Needle suite maintainers',
    maintainer_email='maintainers@needle-force.dev',
    description='Observer, friction and cutting-force estimators, bag tools, Rerun views.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'velocity_observer = needle_force_estimator.ros.observer_node:main',
            'friction_estimator = needle_force_estimator.ros.friction_node:main',
            'cutting_estimator = needle_force_estimator.ros.cutting_node:main',
            'needle_pipeline = needle_force_estimator.ros.pipeline_node:main',
            'bag_recorder = needle_force_estimator.cli.recorder:main',
            'bag_player = needle_force_estimator.cli.player:main',
            'process_bag = needle_force_estimator.cli.process_bag:main',
            'rerun_view = needle_force_estimator.cli.rerun_view:main',
            'identify = needle_force_estimator.cli.identify:main',
            'insertion_controller = needle_force_estimator.ros.insertion_controller_node:main',
        ],
    },
)
