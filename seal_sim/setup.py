"""ament_python / pip metadata of seal_sim.

Console scripts land in ``lib/seal_sim`` (setup.cfg), where ``ros2 run seal_sim <exe>`` looks.
ROS client libraries (rclpy, message packages) are declared in package.xml, not here:
on a ROS install they are not pip distributions.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "seal_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios/suite", glob("config/scenarios/suite/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "pyyaml", "numba", "seal_msgs_py"],
    zip_safe=True,
    maintainer="SEAL-py developers",
    maintainer_email="dev@seal-py.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "px4_endpoint = seal_sim.px4_endpoint:main",
            "map_publisher_node = seal_sim.map_publisher_node:main",
            "sim_node = seal_sim.sim_node:main",
        ],
        "seal_py.warmup": ["seal_sim = seal_sim.warmup:warm_up"],
    },
)
