from setuptools import find_packages, setup

package_name = 'lilo_scenarios'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='LiloDriver maintainers',
    maintainer_email='maintainers@lilodriver.org',
    description='The synthetic nuPlan-format benchmark: generator, hard-split selection, scene renderer, lilo data.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'lilo.commands': [
            'data = lilo_scenarios.data_cmd:register',
        ],
    },
)
