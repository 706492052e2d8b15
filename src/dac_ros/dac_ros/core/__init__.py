"""The DAC core: absorbing states, buffers, TD3, discriminators, agents, evaluation, the loop.

Pure Python/PyTorch/numpy; nothing here imports rclpy.
"""
from dac_ros.core.agent import DACAgent
from dac_ros.core.bc import BCAgent
from dac_ros.core.config import AgentConfig, BCConfig, DiscriminatorConfig, TD3Config, variant
from dac_ros.core.episodes import Episode

__all__ = ["AgentConfig", "BCAgent", "BCConfig", "DACAgent", "DiscriminatorConfig", "Episode", "TD3Config",
           "variant"]
