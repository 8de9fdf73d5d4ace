# A training distribution wider than the realistic model it is evaluated on (`env=sim2real`): latency biased
# to a whole period (2.5-5 ms), +-10 % on g and the supply as well, and the bearing frictions over +-95 %.
# Results against sim2real's own training in BENCHMARKS.md (deployable policy).
defaults:
  - sim2real
  - _self_

latency: [0.0025, 0.005]
randomization:
  relative_range: 0.1
  per_parameter:
    arm.damping: 0.95
    pendulum.damping: 0.95
