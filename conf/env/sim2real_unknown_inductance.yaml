# The realistic model for a rig whose motor inductance is not known: Table I's 0.2509 H (L/R 37 ms) may be a
# slip for mH, and a policy trained on it alone holds about 55 % of realistic episodes at a few mH. Half of the
# episodes keep sim2real's 0.25 H +-30 %, the other half draw the inductance log-uniformly from 2.5 mH to
# 0.33 H (each env row then runs the motor model its own L/R needs). Results in BENCHMARKS.md (2026-12-24).
defaults:
  - sim2real
  - _self_

randomization:
  log_uniform_factor:
    motor.inductance: [0.01, 1.3]
  log_uniform_share: 0.5
