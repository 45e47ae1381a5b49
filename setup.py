"""retarget_ros: ament_python package (installed with pip into the project venv by ./run)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "retarget_ros"

NODES = {
    "mocap_player": "retarget_ros.nodes.mocap_player:main",
    "human_zmp_estimator": "retarget_ros.nodes.human_zmp_estimator:main",
    "kinematic_mapper": "retarget_ros.nodes.kinematic_mapper:main",
    "dynamic_mapping_service": "retarget_ros.nodes.dynamic_mapping_service:main",
    "robot_bridge": "retarget_ros.nodes.robot_bridge:main",
    "balance_controller": "retarget_ros.nodes.balance_controller:main",
}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config/robots", glob("config/robots/*.yaml")),
        ("share/" + package_name + "/config/humans", glob("config/humans/*.yaml")),
        ("share/" + package_name + "/config/controllers", glob("config/controllers/*.yaml")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="retarget_ros maintainers",
    maintainer_email="maintainers@example.com",
    description="Human mocap to dynamically stable humanoid motion, as a ROS 2 node graph with MuJoCo.",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": ["retarget-ros = retarget_ros.cli:main"]
        + [f"retarget-{name.replace('_', '-')} = {target}" for name, target in NODES.items()],
    },
)
