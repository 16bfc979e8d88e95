from glob import glob

from setuptools import find_packages, setup

package_name = 'lilo_reasoner'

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
    description='Prompt generation, LLM backends, decision parsing; reasoner node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'reasoner_node = lilo_reasoner.reasoner_node:main',
        ],
        'lilo.commands': [
            'reasoner = lilo_reasoner.cli:register',
        ],
    },
)
