"""PyBullet Kuka IIWA block-world simulator: the library (no rclpy) and the kuka_sim node.

Importing the package registers the gymnasium environments
``dac_kuka_sim/KukaReach-v0`` and ``dac_kuka_sim/KukaPushNext-v0``
(see :mod:`dac_kuka_sim.env`); pybullet is loaded only with the simulator itself
(``KukaBlockEnv``, :mod:`dac_kuka_sim.env`), so the nodes that use only the layout or
:mod:`dac_kuka_sim.teardown` do not load it. The ROS 2 node lives in
:mod:`dac_kuka_sim.kuka_sim_node`, the only module that imports rclpy at its top
(:mod:`dac_kuka_sim.teardown` imports it when it closes a node).
"""
import gymnasium as _gym

from .config import SimConfig
from .layout import PUSH_NEXT, REACH, TASKS, observation_layout

__all__ = ["KukaBlockEnv", "SimConfig", "observation_layout", "REACH", "PUSH_NEXT", "TASKS", "GYM_IDS"]

#: gymnasium id of each task.
GYM_IDS = {REACH: f"dac_kuka_sim/{REACH}", PUSH_NEXT: f"dac_kuka_sim/{PUSH_NEXT}"}

for _task, _gym_id in GYM_IDS.items():
    if _gym_id not in _gym.registry:
        _gym.register(id=_gym_id, entry_point="dac_kuka_sim.env:KukaBlockEnv", kwargs={"task": _task})


def __getattr__(name: str):
    if name == "KukaBlockEnv":  # the simulator, and pybullet with it, only when asked for
        from .env import KukaBlockEnv

        return KukaBlockEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
