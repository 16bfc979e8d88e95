from glob import glob

from setuptools import find_packages, setup

package_name = 'lilo_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    package_data={package_name: ['*.yaml', '**/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='LiloDriver maintainers',
    maintainer_email='maintainers@lilodriver.org',
    description='Graph wiring: the in-process graph runner, regression-bag recording, bringup helpers.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'viz_node = lilo_bringup.viz_node:main',
            'recorder_node = lilo_bringup.recorder_node:main',
        ],
        'lilo.graph': [
            'runner = lilo_bringup.graph_runner',
        ],
        'lilo.planners': [
            'lilodriver = lilo_bringup.lilodriver.factory:build',
        ],
        'lilo.commands': [
            'experiment = lilo_bringup.experiments.cli:register',
        ],
    },
)
