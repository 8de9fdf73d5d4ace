"""The swing-up-and-balance task: reset distribution, reward (eq. 20), termination."""

from rip_torchrl.task.reset import ResetDistribution
from rip_torchrl.task.reward import RewardWeights, SwingUpReward, wrap_angle

__all__ = ["ResetDistribution", "RewardWeights", "SwingUpReward", "wrap_angle"]
