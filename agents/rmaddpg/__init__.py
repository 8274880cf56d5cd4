"""R-MADDPG for the guide–scout game (paper Sec. IV-B) as a Stable-Baselines3 algorithm."""

from agents.rmaddpg.buffers import RecurrentReplayBuffer, RecurrentReplaySamples
from agents.rmaddpg.policies import MultiInputPolicy, RMADDPGPolicy, noise_sigma
from agents.rmaddpg.rmaddpg import RMADDPG

__all__ = [
    "RMADDPG",
    "MultiInputPolicy",
    "RMADDPGPolicy",
    "RecurrentReplayBuffer",
    "RecurrentReplaySamples",
    "noise_sigma",
]
