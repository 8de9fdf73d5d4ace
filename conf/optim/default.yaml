actor_lr: 1.0e-4           # Table II
critic_lr: 1.0e-3          # Table II (both critics)
grad_clip: 1.0             # Table II gradient threshold, all three networks
