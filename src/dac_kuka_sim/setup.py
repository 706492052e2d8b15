"""ament_python package dac_kuka_sim: the simulator library and its node."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dac_kuka_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dac-ros maintainers",
    maintainer_email="maintainers@dac-ros.dev",
    description="PyBullet Kuka IIWA block-world simulator for imitation learning.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "kuka_sim = dac_kuka_sim.kuka_sim_node:main",
        ],
    },
)
