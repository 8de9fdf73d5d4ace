num_envs: 8                # envs stepped as one batch (vectorized collection)
frames_per_batch: 64       # env steps per collector batch (all envs together)
init_random_frames: 5000   # uniformly random actions before the policy acts
updates_per_frame: 1.0     # Table II "learning frequency 1": one gradient step per env step
