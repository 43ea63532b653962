"""ament_python / pip metadata of seal_msgs_py.

Console scripts land in ``lib/seal_msgs_py`` (setup.cfg), where ``ros2 run seal_msgs_py <exe>`` looks.
ROS client libraries (rclpy, message packages) are declared in package.xml, not here:
on a ROS install they are not pip distributions.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "seal_msgs_py"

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
    install_requires=["setuptools", "numpy", "pyyaml", "pymavlink", "numba"],
    zip_safe=True,
    maintainer="SEAL-py developers",
    maintainer_email="dev@seal-py.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "seal_warmup = seal_msgs_py.warmup:main",
            "seal_topics = seal_msgs_py.topics:main",
        ],
        "seal_py.warmup": ["seal_msgs_py = seal_msgs_py.warmup:warm_up"],
    },
)
