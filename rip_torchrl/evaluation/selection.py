"""Which actor of a training run to ship: each candidate judged on resets the training never evaluated.

A run's `best.pt` is the actor of its best evaluation return, on the training's own 100 fixed resets
(seed + 10,000): picked on those resets, it reads high on them and was 5 points below the run's final actor
on 300 other resets (BENCHMARKS.md, issue 16). So the shipped actor is chosen here instead, among every
seed's candidates of a run (a vectorized run's `seed_<n>/` directories, or one run directory):

- `best.pt` and `actor.pt` (the final actor), both the run's Polyak-averaged actor;
- `average.pt`, the uniform weight average of those two (a two-point stochastic weight average; written
  into the run directory, so rip-eval and rip-export can read it like any other checkpoint);
- `distilled.pt` where `benchmarks/distil_rescues.py` wrote one: an actor above refined on the swing-ups a
  search rescued for it (docs/evaluation.md), judged like the rest, so it ships only where it is better.

Each candidate runs `episodes` resets of every `SCORED_CONDITIONS` condition drawn with `seed` (the goal's
own table uses seed 0: pick another seed so the table stays an unbiased report). A candidate below
`min_nominal_success` with ideal sensors on the nominal plant is out (and not flown further); the rest are
ranked by the mean success over the scored conditions, then by the realistic model's. The winner is copied
to `selected.pt` in its run directory and everything is recorded in the run's `selection.json`.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from rip_torchrl.evaluation.cli import compose_eval_config, summarize
from rip_torchrl.evaluation.files import atomic_path, write_json
from rip_torchrl.evaluation.policies import PolicyError
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.run_directory import saved_run_config

SELECTION_FILE = "selection.json"
SELECTED_FILE = "selected.pt"
AVERAGE_FILE = "average.pt"
AVERAGED_FILES = ("best.pt", "actor.pt")
DISTILLED_FILE = "distilled.pt"
# The conditions a candidate is ranked by (rip-eval overrides), and the gate it must pass first.
SCORED_CONDITIONS: dict[str, list[str]] = {"realistic": ["env=sim2real"], "stress": ["env=stress"]}
NOMINAL_CONDITION: list[str] = ["env=default"]


class SelectionError(PolicyError):
    """No run directory, no candidate, or no candidate passes the nominal gate."""


@dataclass(frozen=True)
class Judged:
    """One candidate's success rates (0..1) on the selection's resets."""

    path: str
    nominal: float
    scored: dict[str, float]  # empty for a candidate below the nominal gate: it is not flown on them

    @property
    def score(self) -> float | None:
        return sum(self.scored.values()) / len(self.scored) if self.scored else None


def seed_run_directories(run: Path) -> list[Path]:
    """`run` itself, or a vectorized run's `seed_<n>/` directories in seed order."""
    run = Path(run)
    seeds = sorted((path for path in run.glob("seed_*") if path.is_dir()), key=lambda path: int(path.name[5:]))
    if seeds:
        return seeds
    if any((run / name).is_file() for name in AVERAGED_FILES):
        return [run]
    raise SelectionError(f"{run}: neither a run directory (best.pt, actor.pt) nor a vectorized run (seed_<n>/)")


def average_actor_files(files: Sequence[Path]) -> dict:
    """The actor-file payload whose weights are the uniform mean of `files`' actors (their `algo` must match;
    `frames` is the latest)."""
    payloads = [checkpoint.load(file) for file in files]
    algos = {json.dumps(payload["algo"], sort_keys=True, default=str) for payload in payloads}
    if len(algos) != 1:
        raise SelectionError(f"{', '.join(map(str, files))}: the actors were trained with different `algo` configs")
    names = payloads[0]["actor"].keys()
    weights = {name: torch.stack([payload["actor"][name] for payload in payloads]).mean(0) for name in names}
    return payloads[0] | {"actor": weights, "frames": max(payload["frames"] for payload in payloads)}


def candidates(run_dir: Path) -> list[Path]:
    """`run_dir`'s candidate actor files; writes its `average.pt` when it has both averaged files."""
    present = [run_dir / name for name in AVERAGED_FILES if (run_dir / name).is_file()]
    if len(present) == len(AVERAGED_FILES):
        checkpoint.atomic_save(average_actor_files(present), run_dir / AVERAGE_FILE)
        present.append(run_dir / AVERAGE_FILE)
    if (run_dir / DISTILLED_FILE).is_file():
        present.append(run_dir / DISTILLED_FILE)
    return present


def trained_plant(run_dir: Path) -> str:
    """The name of the plant rip-eval flies `run_dir`'s checkpoints on: the one its saved config trained on, else
    rip-eval's default."""
    saved = saved_run_config(run_dir)
    plant = saved[0].plant if saved is not None and "plant" in saved[0] else compose_eval_config().plant
    return str(plant.name)


def success_rate(path: Path, overrides: Sequence[str], episodes: int, seed: int, plant: str | None) -> float:
    """rip-eval's success rate of checkpoint `path` on `episodes` resets of `overrides` drawn with `seed`, on
    `plant` (None: rip-eval's own choice, the plant values the run saved)."""
    run = ["policy=checkpoint", f"path={path}", f"episodes={episodes}", f"seed={seed}", *overrides]
    return summarize(run + ([f"plant={plant}"] if plant else []))["success"]["rate"]


def judge(path: Path, episodes: int, seed: int, plant: str | None, min_nominal_success: float) -> Judged:
    """The nominal gate first; only a candidate that passes it is flown on the scored conditions."""
    nominal = success_rate(path, NOMINAL_CONDITION, episodes, seed, plant)
    if nominal < min_nominal_success:
        return Judged(str(path), nominal, {})
    scored = {
        name: success_rate(path, overrides, episodes, seed, plant) for name, overrides in SCORED_CONDITIONS.items()
    }
    return Judged(str(path), nominal, scored)


def select_actor(
    run: Path,
    episodes: int,
    seed: int,
    plant: str | None = None,
    min_nominal_success: float = 0.99,
    progress: Callable[[str], None] = print,
) -> Path:
    """Judge every candidate of `run` on `plant` (by default the plant the run trained on), copy the best to
    `selected.pt` beside it, record all in `run/selection.json`; returns the selected file."""
    run = Path(run)
    run_dirs = seed_run_directories(run)
    judged_on = plant or trained_plant(run_dirs[0])  # a vectorized run's seeds share one config
    judged = []
    for run_dir in run_dirs:
        for path in candidates(run_dir):
            judged.append(judge(path, episodes, seed, plant, min_nominal_success))
            scores = ", ".join(f"{name} {100 * rate:.1f} %" for name, rate in judged[-1].scored.items())
            progress(f"{path}: nominal {100 * judged[-1].nominal:.1f} %, {scores or 'below the gate: out'}")
    eligible = [entry for entry in judged if entry.scored]
    if not eligible:
        raise SelectionError(f"{run}: no candidate reaches {100 * min_nominal_success:.0f} % success with ideal "
                             f"sensors on the nominal plant ({len(judged)} judged)")  # fmt: skip
    winner = max(eligible, key=lambda entry: (entry.score, entry.scored["realistic"]))
    selected = Path(winner.path).with_name(SELECTED_FILE)
    with atomic_path(selected) as temporary:
        shutil.copyfile(winner.path, temporary)
    write_json(
        run / SELECTION_FILE,
        {
            "selected": str(selected),
            "selected_from": winner.path,
            "episodes": episodes,
            "seed": seed,
            "plant": judged_on,
            "min_nominal_success": min_nominal_success,
            "conditions": {"nominal": NOMINAL_CONDITION, **SCORED_CONDITIONS},
            "candidates": [asdict(entry) | {"score": entry.score} for entry in judged],
        },
    )
    return selected


def selected_seed_run(run: Path) -> Path:
    """The run directory (`run` itself, or a vectorized run's seed_<n>/) holding the selected actor: its
    config, logs and agent.pt. Found on disk, so it holds wherever the run directory was moved to."""
    found = [directory for directory in seed_run_directories(run) if (directory / SELECTED_FILE).is_file()]
    if len(found) != 1:
        raise SelectionError(f"{run}: {len(found)} directories hold a {SELECTED_FILE} (select an actor first)")
    return found[0]


def selected_actor(run: Path) -> Path:
    """The file an earlier `select_actor(run, ...)` selected."""
    record = Path(run) / SELECTION_FILE
    if not record.is_file():
        raise SelectionError(f"{record}: missing (select an actor of {run} first)")
    return Path(json.loads(record.read_text())["selected"])
