from glob import glob

from setuptools import find_packages, setup

package_name = "relpose_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "numba", "clarabel", "opencv-python-headless",
                      "threadpoolctl", "rosbags", "matplotlib", "pyarrow", "PyYAML"],
    extras_require={"ray": ["ray"], "colmap": ["pycolmap"]},
    zip_safe=True,
    maintainer="relpose_ros maintainers",
    maintainer_email="relpose@example.com",
    description="Certifiably globally optimal two-view relative pose for ROS 2",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "relpose_demo = relpose_ros.cli.demo:main",
            "relpose_bench = relpose_ros.bench.commands:main",
            "relpose_node = relpose_ros.ros.node:main",
            "relpose_frontend = relpose_ros.ros.frontend_node:main",
            "relpose_record_bag = relpose_ros.cli.record_bag:main",
            "relpose_record_tum = relpose_ros.cli.record_tum:main",
            "relpose_synth_bag = relpose_ros.cli.synth_bag:main",
            "relpose_replay = relpose_ros.cli.replay:main",
            "relpose_batch = relpose_ros.cli.batch:main",
        ],
    },
)
