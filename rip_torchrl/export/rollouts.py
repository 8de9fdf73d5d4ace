"""Closed-loop rollouts of a policy through `rip-eval`'s episode runner: calibration data and Table III numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from torchrl.envs import TransformedEnv

from rip_torchrl.evaluation.metrics import aggregate
from rip_torchrl.evaluation.policies import Policy
from rip_torchrl.evaluation.rollout import run_episodes


def closed_loop_observations(env: TransformedEnv, policy: Policy, count: int, seed: int) -> np.ndarray:
    """The first `count` observations, float32 [count, 7], that `policy` meets in full seeded episodes.

    One episode per env row (`env.base_env.max_steps` steps each); after an early termination the
    row goes on from a fresh reset, as in training, so every observation is one the policy produced.
    """
    available = env.batch_size.numel() * env.base_env.max_steps
    if count > available:
        raise ValueError(f"{count} observations need more than {env.batch_size.numel()} episodes of env rows")
    observations = run_episodes(env, policy, seed).observations
    return observations.reshape(-1, observations.shape[-1])[:count].numpy().astype(np.float32)


def closed_loop_summary(env: TransformedEnv, policy: Policy, seed: int) -> dict[str, Any]:
    """Success rate and swing-up time (median, worst) over one episode per env row, resets seeded by `seed`."""
    summary = aggregate(run_episodes(env, policy, seed).metrics())
    swing_up = summary["swing_up_time"]
    return {
        "episodes": env.batch_size.numel(),
        "success_rate": summary["success"]["rate"],
        "swing_up_time_median_s": None if math.isnan(swing_up["median"]) else swing_up["median"],
        "swing_up_time_worst_s": None if math.isnan(swing_up["worst"]) else swing_up["worst"],
    }


def matches_reference(
    result: dict[str, Any], reference: dict[str, Any], success_tolerance: float, time_tolerance: float
) -> bool:
    """Success rate within `success_tolerance` (absolute) of the reference's, and median swing-up time
    within `time_tolerance` (relative) of it."""
    if abs(result["success_rate"] - reference["success_rate"]) > success_tolerance + 1e-12:
        return False
    time, reference_time = result["swing_up_time_median_s"], reference["swing_up_time_median_s"]
    if time is None or reference_time is None:
        return time is None and reference_time is None
    return abs(time - reference_time) <= time_tolerance * reference_time
