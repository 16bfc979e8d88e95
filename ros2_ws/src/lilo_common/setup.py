import shutil
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

package_name = 'lilo_common'
MSGS_SRC = Path(__file__).resolve().parent.parent / 'lilo_msgs'


class BuildPyWithInterfaces(build_py):
    """Ship a copy of lilo_msgs' .msg/.srv files inside the built package (lilo_common/messages/interfaces),
    so a pip- or colcon-installed lilo_common finds them without ROS. The repository holds one copy only."""

    def run(self):
        super().run()
        target = Path(self.build_lib) / package_name / 'messages' / 'interfaces'
        for kind in ('msg', 'srv'):
            files = sorted((MSGS_SRC / kind).glob('*.' + kind))
            if files:
                (target / kind).mkdir(parents=True, exist_ok=True)
            for f in files:
                shutil.copy2(f, target / kind / f.name)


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
    cmdclass={'build_py': BuildPyWithInterfaces},
    maintainer='LiloDriver maintainers',
    maintainer_email='maintainers@lilodriver.org',
    description='ROS-free shared core of LiloDriver: state and geometry types, nuPlan map and log IO, message codecs, node runtime hosts.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'lilo = lilo_common.cli:main',
        ],
        'lilo.commands': [
            'bench = lilo_common.bench_cmd:register',
        ],
    },
)
