# Root config: one option per group. `rip-train plant=qube_servo2 env=sim2real`.
defaults:
  - plant: seed_rip
  - reward: default
  - env: default
  - _self_

seed: 0
