# rip-eval: a policy on a plant over N seeded episodes: Table III metrics, plots, robustness.
#   rip-eval policy=baseline plant=qube_servo2
#   rip-eval policy=checkpoint path=outputs/2026-12-13/10-00-00     # best.pt, else actor.pt, else last.pt
#   rip-eval policy=onnx path=export/reference/actor.onnx
#   rip-eval sweep=robustness                                       # conf/sweep/robustness.yaml
#   rip-eval env=sim2real episodes=200
#   rip-eval recording=outputs/hil/recording.npz                    # what a board measured and commanded
# Outputs (metrics.json, PNGs, GIF, robustness CSV) go to the Hydra run dir.
defaults:
  - plant: seed_rip
  - reward: default
  - env: default
  - sweep: null
  - _self_

policy: null               # checkpoint | onnx | int8 | c | baseline; null: from path (.pt or run dir, .onnx, .c,
                           # actor_int8.json), or the baseline without one
path: null                 # the policy's file or rip-train run dir (all kinds but baseline)
episodes: 100              # seeded episodes, all in one batched env
seed: 0                    # seeds the env's resets (and noise, randomization): same seed, same episodes
threads: 1                 # torch intra-op threads
arm_travel: null           # rad: success keeps the arm inside +-arm_travel; null: Table III's pi/3
recording: null            # a firmware recording (.npz of rip-hil/rip-monitor --record): its metrics, no policy run
plots:
  trajectories: true       # trajectories.png: pendulum angle, arm angle, voltage over time
  max_episodes: 20         # thin lines drawn in trajectories.png
  animation: true          # swing_up.gif of the median episode
  training_run: null       # a rip-train run dir for training_curve.png (default: the checkpoint's run, if it logged returns)

hydra:
  help:
    app_name: rip-eval
    header: |
      rip-eval: a policy (checkpoint, onnx, int8, c, baseline) over seeded episodes: Table III and steady-state metrics, plots (docs/evaluation.md).
      rip-eval path=<run dir | .pt | .onnx | .c> (the policy kind follows the file) | rip-eval policy=onnx path=export/reference/actor.onnx env=sim2real
      Options are key=value overrides of the config below; groups choose a preset (group=option).
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
