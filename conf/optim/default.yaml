actor_lr: 1.0e-3           # Table II says 1e-4; 1e-3 is what our learning runs used (BENCHMARKS.md)
critic_lr: 1.0e-3          # Table II (both critics)
grad_clip: 1.0             # Table II gradient threshold, all three networks
