# rip-eval sweep=robustness: success rate and swing-up time of one policy (built on the nominal
# plant) under model error, encoders, noise and action delay; robustness.csv + robustness.png.
episodes: 20               # seeded episodes per setting (the same resets in every setting)
parameters: []             # dotted plant keys swept one at a time; [] = every physical parameter
perturbations: [-0.3, -0.2, -0.1, 0.1, 0.2, 0.3]
random_ranges: [0.1, 0.2, 0.3]          # all parameters at once, each scaled by 1 + U(-r, r) per episode
counts_per_revolution: [0, 1024, 2048]  # encoder counts per revolution; 0 = ideal angles
angle_noise_std: [0.0, 0.002]           # rad, Gaussian, on each measured angle
action_delays: [0, 1, 2, 3]             # control periods between the policy and the amplifier
