"""rip_torchrl: model-free TD3 swing-up and balance of a rotary inverted pendulum on TorchRL.

Layout: `plant` (physics: parameters, equations of motion, integration,
sensors), `task` (reset, reward, randomization), `envs` (TorchRL and
gymnasium adapters), `control` (classical baseline controllers).
"""

import gymnasium

gymnasium.register(
    id="rip_torchrl/SwingUp-v0", entry_point="rip_torchrl.envs.gym_env:SwingUpEnv", max_episode_steps=1000
)  # conf/env/default.yaml: 5 s at 200 Hz (tests/envs/test_gym_env.py)
