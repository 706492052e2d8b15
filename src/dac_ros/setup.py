"""ament_python package dac_ros: the DAC core, the bag tools and the nodes."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dac_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["web/*"]},  # web_teleop's page
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dac-ros maintainers",
    maintainer_email="maintainers@dac-ros.dev",
    description="Discriminator-Actor-Critic imitation learning over ROS 2.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dac_train = dac_ros.train_cli:main",
            "dac_bag = dac_ros.bag_cli:main",
            "demo_recorder = dac_ros.demo_recorder_node:main",
            "synthetic_teleop = dac_ros.synthetic_teleop_node:main",
            "device_teleop = dac_ros.device_teleop_node:main",
            "keyboard_teleop = dac_ros.keyboard_teleop_node:main",
            "web_teleop = dac_ros.web_teleop_node:main",
            "dac_learner = dac_ros.dac_learner_node:main",
        ],
    },
)
