capacity: 1000000          # Table II buffer length
batch_size: 128            # Table II mini-batch size
n_steps: 1                 # n-step returns; the critics' target then discounts by gamma^n (TorchRL's
                           # MultiStepTransform writes steps_to_next_obs, which TD0Estimator reads)
mirror_fraction: 0.0       # of each mini-batch mirrored, (theta, phi, u) -> (-theta, -phi, -u): the rig's
                           # symmetry (rip_torchrl/rl/symmetry.py); 0 = the paper's plain sampling. Off here:
                           # it lifts qube_servo2's seeds, not seed_rip's (BENCHMARKS.md), so qube_servo2's own
                           # settings turn it on (conf/plant_training/qube_servo2.yaml)
