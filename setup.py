"""Setuptools script of the ``servo_backlash`` ament_python package.

colcon (ament_python build type) runs this as
``setup.py install --prefix P --single-version-externally-managed --record F``; a venv user runs
``pip install -e . --no-deps`` (see the Makefile).
"""

from __future__ import annotations

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'servo_backlash'

setup(
    name=PACKAGE_NAME,
    version='0.1.0',  # keep equal to package.xml <version> and servo_backlash.__version__
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE_NAME}']),
        (f'share/{PACKAGE_NAME}', ['package.xml']),
        (f'share/{PACKAGE_NAME}/config', sorted(glob('config/*.yaml'))),
        (f'share/{PACKAGE_NAME}/launch', sorted(glob('launch/*.launch.py'))),
    ],
    # Deliberately empty. On a full ROS 2 install rclpy and the message packages come from apt
    # (rosdep, through package.xml's exec_depends) and pip must not pull ros-jazzy-* wheels over
    # them; numpy/scipy/matplotlib likewise come from python3-* Debian packages there. In the
    # venv every dependency is pinned in requirements.txt, which the Makefile installs.
    install_requires=[],
    zip_safe=False,
    maintainer='servo_backlash developers',
    maintainer_email='servo_backlash@example.invalid',
    description='Servomechanism with Coulomb friction and backlash: exact simulation, '
    'describing-function analyses, ROS 2 nodes and MCAP replay.',
    license='Apache-2.0',
    python_requires='>=3.11',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'servo-backlash = servo_backlash.cli.main:entry_point',
            'plant_node = servo_backlash.nodes.plant_node:main',
            'analysis_node = servo_backlash.nodes.analysis_node:main',
        ],
    },
)
