"""ament_python / pip metadata of seal_controller.

Console scripts land in ``lib/seal_controller`` (setup.cfg), where ``ros2 run seal_controller <exe>`` looks.
ROS client libraries (rclpy, message packages) are declared in package.xml, not here:
on a ROS install they are not pip distributions.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "seal_controller"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios", glob("config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "casadi", "pymavlink", "seal_msgs_py"],
    zip_safe=True,
    maintainer="SEAL-py developers",
    maintainer_email="dev@seal-py.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "controller_node = seal_controller.controller_node:main",
            "mavlink_bridge_node = seal_controller.mavlink_bridge_node:main",
        ],
        "seal_py.warmup": ["seal_controller = seal_controller.warmup:warm_up"],
    },
)
