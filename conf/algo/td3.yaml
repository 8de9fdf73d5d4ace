# TD3 (seed Section II.B): twin critics, clipped double-Q, target policy
# smoothing, delayed actor updates. Table II leaves gamma, tau and the noises
# unstated: gamma and the target smoothing are MATLAB's rlTD3AgentOptions
# defaults, policy_delay TD3's own 2; tau (MATLAB 0.005) and the exploration
# (MATLAB: white Gaussian 0.1) are ours, see BENCHMARKS.md for what they changed.
name: td3
gamma: 0.99
tau: 0.01                  # soft target update (eq. 14)
policy_noise: 0.2          # target policy smoothing sigma (eq. 13)
noise_clip: 0.5            # c of eq. 13
policy_delay: 2            # actor and target updates every 2 critic updates
exploration: ou            # gaussian (white) | ou (Ornstein-Uhlenbeck, temporally correlated)
exploration_sigma: 0.3     # std of the exploration noise on the normalized action
exploration_correlation_steps: 30  # ou only: noise correlation time in env steps (0.15 s at 200 Hz)
loss_function: l2          # squared Bellman error as in eq. 9 (TorchRL defaults to smooth_l1)
hidden_sizes: [64, 64]     # seed Figs. 5-6: 64-64 ReLU actor and critics
critic_hidden_sizes: []    # ours: the critics' widths when they differ from the actor's ([] = hidden_sizes)
# Ours: a LayerNorm after each hidden layer of the critics (the actor, which is exported, stays the
# seed's): without it most seeds did not reach 100 % (BENCHMARKS.md, Training, and the paper ablation).
# false gives the seed's critics.
critic_layer_norm: true
# Ours: the evaluated, saved (best.pt, actor.pt) and exported actor is a Polyak average of the trained
# one, w_avg <- w_avg + tau (w - w_avg) after each actor update, so over the last ~1/tau actor updates
# (4,000 frames at collector.updates_per_frame 2 and policy_delay 2; 2,000 for ddpg and sac, whose
# actor updates at every gradient step). The trained actor's evaluation swings from one evaluation to
# the next; the average's far less (BENCHMARKS.md, Training).
# 1.0 evaluates and ships the trained actor itself.
actor_average_tau: 2.5e-4
# Action smoothness (rip_torchrl/rl/smoothness.py, CAPS): penalties on the actor loss that bound the
# policy's gain, so that it survives encoder quantization and int8 export (BENCHMARKS.md: without
# them the actor's gain is far higher and it chatters on 2048-count encoders).
smoothness_spatial_weight: 1.0
smoothness_temporal_weight: 0.1
# per feature [sin th, cos th, dth, sin phi, cos phi, dphi, u_prev]: ~3 counts of a 2048-count encoder,
# the velocity estimate's quantization noise, exact previous action
smoothness_observation_std: [0.01, 0.01, 0.3, 0.01, 0.01, 0.3, 0.0]
# Asymmetric actor-critic (ours): the critics also read the env's `privileged` key (true state with the motor
# current, the episode's parameters and latency); the exported actor sees only the observation.
critic_privileged: true
# Fine-tuning (init_from=): the actor's loss adds anchor_weight * mean (pi(s) - pi_init(s))^2, pi_init the
# starting agent's averaged actor (rip_torchrl/rl/fine_tune.py). 0 = off.
anchor_weight: 0.0
# Ours: the actor's pre-tanh output minus its value at the upright-at-rest observation (rl/agents.py,
# ZeroAtUpright), so it outputs exactly 0 V at the goal, the equilibrium of every rig at 0 V. Exported as the same
# MLP with its last bias moved. On for qube_servo2 (conf/plant_training/), whose learned offset parked the arm off
# centre; off here, as on seed_rip it removed no offset that mattered and its balance rang (BENCHMARKS.md).
actor_zero_at_upright: false
