"""System identification against hidden plants: the QEMU firmware's excitation mode drives a plant whose
parameters the fit does not see, the recording goes through `rip-sysid` as a user runs it, and the result
is compared with the hidden truth.

    python benchmarks/sysid.py [--plants 5] [--seconds 10] [--amplitude 3] [--spread 0.3]

Each hidden plant is seed_rip with every parameter a user cannot measure with a ruler, a scale and an
ohmmeter (the inertias, both dampings, the inductance, and the motor constant k_t = k_e) scaled by a factor
drawn uniformly in [1 - spread, 1 + spread]; g, the lengths, the masses, the pendulum's com, the
resistance, the rotor inertia and the supply are what the user measured, and stay. The recording is the
firmware's RECORD frames (2048-count encoders of env=sim2real) of a PRBS with arm centring from hanging
at rest. Goals (issue 18): every identified parameter within 3 % of the truth on every plant; the 1 s
held-out open-loop prediction within 0.05 rad RMS for both angles; rip-sysid under 1 minute.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.hil.build import build_image
from rip_torchrl.hil.constants import firmware_config
from rip_torchrl.hil.loop import EpisodeConditions, HilSession
from rip_torchrl.hil.protocol import Excitation, Excite
from rip_torchrl.hil.qemu import QemuFirmware
from rip_torchrl.plant.dynamics import coefficients

UNMEASURED = ("arm.inertia", "arm.damping", "pendulum.inertia", "pendulum.damping", "motor.inductance",
              "motor.torque_constant")  # fmt: skip


def hidden_plant(prior, seed: int, spread: float):
    generator = np.random.default_rng(seed)
    values = {key: prior.value(key) * float(generator.uniform(1 - spread, 1 + spread)) for key in UNMEASURED}
    ratio = values["motor.torque_constant"] / prior.motor.torque_constant
    values["motor.back_emf_constant"] = prior.motor.back_emf_constant * ratio  # k_t = k_e stays
    return prior.replace(name=f"hidden_{seed}", **values)


def record(firmware, env, plant, seconds: float, amplitude: float, seed: int, path: Path) -> float:
    """Fly the excitation on `plant`; returns the largest |arm angle| (rad)."""
    steps = round(seconds / env.period)
    session = HilSession(firmware.link, firmware.ready, env, seed=seed, record=True)
    request = Excite(int(Excitation.PRBS), amplitude, steps, 5, seed + 1, 0.0, 0.0, 10.0, 0.5)
    hanging = torch.tensor([0.0, math.pi, 0.0, 0.0, 0.0])
    conditions = EpisodeConditions(coefficients(plant, dtype=env.state_dtype))
    episode = session.run_episode(hanging, steps=steps, excitation=request, conditions=conditions)
    ready = firmware.ready
    Recording.from_records([episode.records], ready.period_us * 1e-6, ready.counts_per_revolution, ready.board,
                           ready.config_id, "benchmarks/sysid.py").save(path)  # fmt: skip
    return float(episode.states[:, 0].abs().max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--amplitude", type=float, default=3.0)
    parser.add_argument("--spread", type=float, default=0.3)
    parser.add_argument("--keep", type=Path, default=None, help="keep the recordings and rip-sysid runs here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = firmware_config()
    env = make_base_env(cfg)
    prior = env.plant
    rows = []
    with tempfile.TemporaryDirectory() as temporary, QemuFirmware(build_image("qemu", "f32")) as firmware:
        scratch = args.keep or Path(temporary)
        for seed in range(args.plants):
            truth = hidden_plant(prior, seed, args.spread)
            path = Path(scratch) / f"excitation_{seed}.npz"
            arm_peak = record(firmware, env, truth, args.seconds, args.amplitude, seed, path)
            run = Path(scratch) / f"sysid_{seed}"
            started = time.perf_counter()
            command = [str(Path(sys.executable).with_name("rip-sysid")), f"recordings=[{path}]", f"hydra.run.dir={run}"]
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
            seconds = time.perf_counter() - started
            report = json.loads((run / "identified" / "report.json").read_text())
            errors = {row["parameter"]: row["identified"] / truth.value(row["parameter"]) - 1
                      for row in report["parameters"] if row["status"] == "identified"}  # fmt: skip
            worst = max(errors.items(), key=lambda item: abs(item[1]))
            rms = report["holdout_prediction_rms_rad"]
            rows.append((seed, arm_peak, len(errors), worst, report["kept_prior"], rms, seconds))
            print(f"plant {seed}: arm peak {arm_peak:.2f} rad; {len(errors)} identified, worst {worst[0]} "
                  f"{worst[1]:+.2%}; kept prior {report['kept_prior']}; held-out RMS arm {rms['arm']:.4f} "
                  f"pendulum {rms['pendulum']:.4f} rad; rip-sysid {seconds:.1f} s "
                  f"(fit {report['seconds']:.1f} s)", flush=True)  # fmt: skip
    within = sum(abs(row[3][1]) <= 0.03 for row in rows)
    predicted = sum(max(row[5].values()) <= 0.05 for row in rows)
    times = sorted(row[6] for row in rows)
    print(
        f"identified within 3 %: {within} of {len(rows)} plants; 1 s prediction within 0.05 rad: {predicted} of "
        f"{len(rows)}; rip-sysid median {times[len(times) // 2]:.1f} s ({times[0]:.1f}-{times[-1]:.1f})"
    )
    sys.exit(0 if within == predicted == len(rows) else 1)


if __name__ == "__main__":
    main()
