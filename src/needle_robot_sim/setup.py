from glob import glob

from setuptools import find_packages, setup

package_name = 'needle_robot_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.csv')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Needle suite maintainers',
    maintainer_email='maintainers@needle-force.dev',
    description='Simulated needle-insertion robot and tissue with ground truth.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'robot_sim = needle_robot_sim.sim_node:main',
        ],
    },
)
