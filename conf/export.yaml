# rip-export: one trained actor -> actor.onnx, int8 model (+ QDQ ONNX), C sources, manifest.json.
#   rip-export checkpoint=outputs/2026-12-13/10-00-00 out=export/reference   # run dir: best.pt, else actor.pt
#   rip-export checkpoint=path/to/actor.pt out=/tmp/policy export.observations=2000
# The plant, reward and env groups below (with overrides) are what the export and its closed-loop
# validation use. For a checkpoint inside a run directory the plant must be the one in the run's
# .hydra/config.yaml (its constants go into the exported files); reward/env groups that differ from the
# run's are listed in manifest.json.
defaults:
  - plant: seed_rip
  - reward: default
  - env: default
  - override hydra/job_logging: stdout   # no log file in the working directory
  - _self_

checkpoint: null           # a rip-train run directory or an actor checkpoint (.pt)
out: null                  # output directory (created)
seed: 0                    # calibration rollouts use seed, closed-loop validation seed + 1
threads: 1                 # torch intra-op threads
export:
  observations: 10000      # closed-loop observations for int8 calibration and every parity check
  validation_episodes: 100 # seeded resets per exported variant in the closed-loop validation (0: skip)
  opset: 18                # ONNX opset of actor.onnx and actor_int8_qdq.onnx (>= 17)
  parity_tolerance: 1.0e-5 # max |action - PyTorch action| for actor.onnx and rip_policy_f32.c
  int8_tolerance: 0.03     # 99th percentile of |int8 action - float action|
  swing_up_time_tolerance: 0.1  # relative: each variant's median swing-up time vs the PyTorch actor's
  # Absolute. Swing-up is chaotic: a float ONNX 3.6e-7 away from PyTorch moved the success rate by 2 of 100 episodes for an
  # 80 %-success actor (docs/export.md), so 0 (the issue's "same success rate") flags rounding noise.
  success_rate_tolerance: 0.02
  arm_optimization: [-O3, -funroll-loops]  # arm-none-eabi-gcc flags for the flash/RAM report
  # The integer model (docs/export.md): input_bits=8 first_layer_weight_bits=8 activation_bits=8
  # rounding=nearest equalizations=[0] is the plain CMSIS-NN int8 scheme; the defaults keep the
  # observation's dynamic range in the first layer, the single high-gain output neuron in the last
  # layer and the hidden activations in 16 bits (TFLite's 16x8 mode for the hidden layer): fresh actors
  # measured p99 |int8 - float| 0.024..0.033 with 12-bit inputs and an int8 last layer, 0.009..0.011 so.
  input_bits: 14           # per-feature input codes (2..16); 14 keeps 16-bit first-layer rows at full range in int32
  first_layer_weight_bits: 16  # 8 or 16: the weights of the first AND the last layer; the hidden layers have int8 weights
  activation_bits: 16      # hidden ReLU activations: 8 (int8, CMSIS-NN s8) or 16 (int16, CMSIS-NN s16)
  rounding: gptq           # nearest | gptq (refit to the float pre-activations, then error-compensating rounding)
  equalizations: [0.0, 0.25, 0.5, 0.75, 1.0]  # hidden-range equalization exponents tried; the best is kept

hydra:
  help:
    app_name: rip-export
    header: |
      rip-export: a trained actor to ONNX, int8 and C for the firmware, with parity and closed-loop checks (docs/export.md).
      rip-export checkpoint=<run dir or .pt> out=<dir>
      Options are key=value overrides of the config below; groups choose a preset (group=option).
  output_subdir: null      # everything rip-export writes goes to `out`
  run:
    dir: .
  job:
    chdir: false
