"""`rip-hil`: hardware-in-the-loop. Builds the firmware (a board, a policy precision) and boots it in QEMU,
or attaches to firmware already running on a serial port; runs the Python plant in lock-step with it over
the serial link from seeded resets, and writes what `rip-eval` writes for a pure-simulation run, plus the
raw trajectories:

    rip-hil --episodes 5 --seed 0 --precision q8 --out outputs/hil plant=seed_rip
    rip-hil --fault-demo                 # drive the arm past its limit: FAULT latched, 0 V
    rip-hil --env sim2real --episodes 20 --precision q8   # the realistic model: parameters, latency per episode
    rip-hil --env stress                 # +-20 % on every parameter, one step of action delay
    rip-hil --board stm32f4              # the NUCLEO board's own image, in QEMU's netduinoplus2
    rip-hil --port /dev/ttyACM0          # a board running the firmware (its READY is asked for again)

Output dir: `metrics.json` (Table III metrics, rip-eval's format), `trajectories.png`, `trajectories.npz`
(states [N, T+1, 5], observations [N, T, 7] as the firmware computed them, actions, voltages, valid,
terminated, period). Positional arguments are Hydra overrides of the plant/env config (on top of
env=sim2real, whose encoders and velocity filter the firmware is built for). `--env nominal` (default)
flies the nominal plant in lock-step; `--env sim2real` or `--env stress` draw each episode's parameters,
latency and delay exactly as `rip-eval env=<the same>` does for the same seed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from hydra.errors import HydraException

from rip_torchrl.config import compose_config, key_values_as_options
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.envs.rotary_pendulum import RotaryPendulumEnv
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation.files import atomic_path, write_json
from rip_torchrl.evaluation.metrics import aggregate
from rip_torchrl.evaluation.plots import plot_trajectories
from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.evaluation.report import format_table, metrics_payload
from rip_torchrl.evaluation.rollout import Trajectories
from rip_torchrl.hil.build import PRECISIONS, build_image
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.hil.link import SerialLink, TerminatedError, stop_on_sigterm
from rip_torchrl.hil.loop import (
    EpisodeConditions,
    HilEpisode,
    HilError,
    HilSession,
    check_firmware,
    seeded_conditions,
    trajectories,
)
from rip_torchrl.hil.protocol import Board, Fault, LinkCounters, Ready, State
from rip_torchrl.hil.qemu import MACHINES, QemuFirmware


def seeded_episodes(cfg, episodes: int, seed: int) -> tuple[torch.Tensor, list[EpisodeConditions]]:
    """The initial states [N, 5] and per-episode conditions that `rip-eval` (run_episodes) draws for N
    episodes with `seed` on the env config of `cfg`."""
    return seeded_conditions(make_base_env(cfg, batch_size=(episodes,), seed=seed))


def seeded_resets(cfg, episodes: int, seed: int) -> torch.Tensor:
    """The initial states [N, 5] of `seeded_episodes`."""
    return seeded_episodes(cfg, episodes, seed)[0]


def save_trajectories(trajectory: Trajectories, path: Path) -> None:
    with atomic_path(path) as temporary:
        np.savez(temporary, period=trajectory.period, states=trajectory.states.numpy(),
                 observations=trajectory.observations.numpy(), actions=trajectory.actions.numpy(),
                 voltages=trajectory.voltages.numpy(), valid=trajectory.valid.numpy(),
                 terminated=trajectory.terminated.numpy())  # fmt: skip


@contextmanager
def firmware_link(port: str | None, elf: Path | None, board: str) -> Iterator[tuple[SerialLink, Ready]]:
    """The link and READY frame of the firmware on `port` (which booted before: READY is asked for again),
    else of `board`'s image `elf` booted in QEMU."""
    if port:
        with SerialLink.open(port) as link:
            try:
                yield link, link.request_ready()
            finally:
                link.disarm()
    else:
        with QemuFirmware(elf, board=board) as firmware:
            yield firmware.link, firmware.ready


def run_fault_demo(session: HilSession) -> None:
    """Full voltage from the host until the arm is past its limit, then the firmware's own output."""
    env = session.env
    limit, max_voltage = env.plant.arm.limit, env.plant.motor.max_voltage
    crossed: list[int] = []

    def disturbance(step: int, state: torch.Tensor) -> float | None:
        if not crossed and state[0].abs() > limit:
            crossed.append(step)
        return None if crossed else max_voltage

    episode = session.run_episode(torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0]), steps=200, stop_on_termination=False,
                                  voltage_override=disturbance)  # fmt: skip
    for report in episode.faults:
        print(
            f"FAULT {Fault(report.faults)!r} at step {report.step}, arm {report.arm_angle:.4f} rad (limit {limit:.4f})"
        )
    faulted = (episode.firmware_states == State.FAULT).nonzero()
    if not len(faulted):
        raise HilError("the firmware did not fault although the arm left its travel")
    first = int(faulted[0])
    after = episode.voltages[first:]
    print(f"firmware in FAULT from step {first} to the end ({len(after)} steps), "
          f"max |voltage| since {after.abs().max().item():.3g} V")  # fmt: skip


def whole_number(text: str) -> int:
    """argparse type: an int >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} is not a whole number >= 1")
    return value


def check_writable(directory: Path) -> None:
    """HilError unless files can be written into `directory` (made if missing): found before the episodes."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as error:
        raise HilError(f"--out {directory}: cannot write there ({error.strerror or error})") from None


def make_parser() -> argparse.ArgumentParser:
    """rip-hil's options; the module docstring's first two paragraphs are its description and examples."""
    summary, examples = __doc__.split("\n\n")[:2]
    parser = argparse.ArgumentParser(
        prog="rip-hil",
        description=" ".join(summary.split()).rstrip(":") + ".",
        epilog="examples:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,  # the examples keep their lines
    )
    parser.add_argument("--episodes", type=whole_number, default=5)
    parser.add_argument("--seed", type=int, default=0, help="seed of the resets (the same resets as rip-eval's)")
    parser.add_argument("--steps", type=whole_number, default=None, help="steps per episode (default: the env's, 1000)")
    parser.add_argument("--precision", choices=PRECISIONS, default="f32", help="policy build: float or int8")
    parser.add_argument(
        "--policy-dir",
        type=Path,
        default=None,
        help="rip_policy.h and sources (default: the plant's shipped reference, export/reference for seed_rip, "
        "else a random actor)",
    )
    parser.add_argument("--board", choices=tuple(MACHINES), default="qemu",
                        help="the firmware board to build and boot: qemu (mps2-an386) or stm32f4, the NUCLEO board's "
                             "own code in QEMU's netduinoplus2")  # fmt: skip
    parser.add_argument("--elf", type=Path, default=None, help="a prebuilt image of --board instead of building one")
    parser.add_argument("--port", default=None,
                        help="run against firmware already running on this serial port or pyserial URL "
                             "(/dev/ttyACM0, socket://host:port) instead of booting QEMU")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("outputs/hil") / time.strftime("%Y-%m-%d/%H-%M-%S"),
                        help="output directory (default: outputs/hil/<date>/<time>, a new one per run)")  # fmt: skip
    parser.add_argument("--record", type=Path, default=None,
                        help="also save the firmware's RECORD frames here (.npz, for rip-eval recording=)")  # fmt: skip
    parser.add_argument("--fault-demo", action="store_true", help="show the arm-limit fault path and exit")
    parser.add_argument(
        "--env",
        choices=("nominal", "sim2real", "stress"),
        default="nominal",
        help="the plant the firmware flies: nominal lock-step, or an env preset's per-episode conditions",
    )
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. plant=qube_servo2")
    return parser


@quiet_on_broken_pipe
def main(argv: Sequence[str] | None = None) -> None:
    parser = make_parser()
    args = parser.parse_args(key_values_as_options(argv, parser))
    torch.set_num_threads(1)
    stop_on_sigterm()
    try:
        cfg = firmware_config(args.overrides)
        if args.env != "nominal":
            cfg = compose_config([f"env={args.env}", *args.overrides])
        constants = FirmwareConstants.from_config(cfg)
        check_writable(args.out)
        elf = None
        if not args.port:
            elf = args.elf or build_image(args.board, args.precision, args.policy_dir, args.overrides)
        env = make_base_env(cfg, seed=args.seed)
        with firmware_link(args.port, elf, args.board) as (link, ready):
            check_firmware(ready, constants)
            session = HilSession(link, ready, env, seed=args.seed, record=args.record is not None)
            if args.fault_demo:
                run_fault_demo(session)
                return
            steps = args.steps or env.max_steps
            episodes = []
            initial, conditions = seeded_episodes(cfg, args.episodes, args.seed)
            for index, (state, condition) in enumerate(zip(initial, conditions, strict=True)):
                episodes.append(session.run_episode(state, steps=steps, conditions=condition))
                print(f"episode {index}: {episodes[-1].steps} steps, faults {[f.faults for f in episodes[-1].faults]}")
            counters = link.counters
        write_outputs(args, episodes, env, steps, ready, counters, elf)
    except (RipError, HydraException, FileNotFoundError) as error:
        raise SystemExit(f"rip-hil: error: {error}") from None
    except TerminatedError as stopped:
        raise SystemExit(f"rip-hil: {stopped}") from None


def write_outputs(
    args: argparse.Namespace,
    episodes: list[HilEpisode],
    env: RotaryPendulumEnv,
    steps: int,
    ready: Ready,
    counters: LinkCounters,
    elf: Path | None,
) -> None:
    """rip-eval's table, metrics.json, trajectories.npz/.png, and with --record the firmware's recording."""
    trajectory = trajectories(episodes, env.period, steps)
    where = f"the firmware on {args.port}" if args.port else f"{elf.name} ({args.board}) in QEMU"
    per_episode = trajectory.metrics()
    title = f"rip-hil: {where} ({args.precision}) on {env.plant.name} ({args.env}), {args.episodes} episodes"
    print(format_table(aggregate(per_episode), title))
    header = {"policy": f"firmware-{args.precision}", "board": Board(ready.board).name.lower(),
              "path": args.port or str(elf),
              "plant": env.plant.name, "env": args.env, "episodes": args.episodes,
              "seed": args.seed, "period": env.period,
              "link": {"frames_ok": counters.frames_ok, "dropped": counters.dropped}}  # fmt: skip
    write_json(args.out / "metrics.json", metrics_payload(per_episode, trajectory.states[:, 0], header))
    save_trajectories(trajectory, args.out / "trajectories.npz")
    if args.record is not None:
        runs = [episode.records for episode in episodes]
        recording = Recording.from_records(runs, env.period, ready.counts_per_revolution, ready.board,
                                           ready.config_id, "rip-hil")  # fmt: skip
        recording.save(args.record)
        print(f"wrote {args.record}: {len(episodes)} runs recorded by the firmware")
    plot_trajectories(trajectory, args.out / "trajectories.png", highlight=0)
    print(f"wrote {args.out}/metrics.json, trajectories.npz, trajectories.png")


if __name__ == "__main__":
    main()
