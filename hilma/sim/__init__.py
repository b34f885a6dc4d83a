"""The MuJoCo layer: Go1 asset, scene composition with MjSpec, batched stepping of N envs, throughput probes."""

from hilma.sim.batch import BatchedSim
from hilma.sim.robot import RobotIndex, home_qpos, robot_index, robot_mjcf_path, stance_targets
from hilma.sim.scene import SceneObject, build_scene, build_scene_spec, home_state, sensor_names, sensor_slices

__all__ = [
    "BatchedSim",
    "RobotIndex",
    "SceneObject",
    "build_scene",
    "build_scene_spec",
    "home_qpos",
    "home_state",
    "robot_index",
    "robot_mjcf_path",
    "sensor_names",
    "sensor_slices",
    "stance_targets",
]
