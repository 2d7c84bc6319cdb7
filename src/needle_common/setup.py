from setuptools import find_packages, setup

package_name = 'needle_common'

# no executables: the library the other packages' nodes and tools build on
setup(
    name=package_name, version='0.1.0', packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[('share/ament_index/resource_index/packages', ['resource/' + package_name]),
                ('share/' + package_name, ['package.xml'])],
    install_requires=['setuptools'], zip_safe=False,
    maintainer='Needle suite maintainers',
    maintainer_email='maintainers@needle-force.dev',
    description='Parameter schema, node plumbing, diagnostics, robot geometry (shared).',
    license='Apache-2.0',
)
