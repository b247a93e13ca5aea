"""ament_python build of stepclimb_ros: `colcon build` in a Jazzy workspace, or `pip install -e .` here."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "stepclimb_ros"

# Every node and tool, as `ros2 run stepclimb_ros <name>` finds them under lib/stepclimb_ros.
CONSOLE_SCRIPTS = [
    "stepclimb-reference = stepclimb_ros.tools.reference_calculator:main",
    "stepclimb-motor-emulator = stepclimb_ros.tools.motor_emulator_cli:main",
    "stepclimb-bringup = stepclimb_ros.tools.bringup:main",
    "stepclimb-experiment = stepclimb_ros.tools.experiment_cli:main",
    "stepclimb-urdf = stepclimb_ros.tools.urdf:main",
    "stepclimb-record = stepclimb_ros.tools.record:main",
    "stepclimb-analyze = stepclimb_ros.tools.analyze:main",
    "joint_state_node = stepclimb_ros.nodes.joint_state_node:main",
    "reference_node = stepclimb_ros.nodes.reference_node:main",
    "wheel_driver_node = stepclimb_ros.nodes.wheel_driver_node:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(f for f in glob("config/*") if os.path.isfile(f))),
        (f"share/{PACKAGE}/config/sros2", sorted(glob("config/sros2/*"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="stepclimb_ros maintainers",
    maintainer_email="maintainers@stepclimb-ros.invalid",
    description="Configuration-based wheel control for step-climbing vehicles with passive links.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
