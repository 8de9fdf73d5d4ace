"""The policy's observation (eq. 16): what the env's transforms concatenate, the exported policy's input
and the firmware's observation builder, in this order.

    observation = [sin theta, cos theta, dtheta, sin phi, cos phi, dphi, u_prev]
"""

from __future__ import annotations

OBSERVATION_KEYS = (
    "sin_arm_angle",
    "cos_arm_angle",
    "arm_velocity",
    "sin_pendulum_angle",
    "cos_pendulum_angle",
    "pendulum_velocity",
    "previous_action",
)
OBSERVATION_DIM = len(OBSERVATION_KEYS)
