"""The shipped actor is chosen among a run's checkpoints on resets its training never evaluated."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from rip_torchrl.config import compose_config
from rip_torchrl.evaluation.selection import (
    AVERAGE_FILE,
    DISTILLED_FILE,
    SELECTED_FILE,
    SELECTION_FILE,
    SelectionError,
    average_actor_files,
    candidates,
    seed_run_directories,
    select_actor,
    selected_actor,
    selected_seed_run,
)
from rip_torchrl.rl import checkpoint

# The shipped reference run's seed whose actor the selection chose (a vectorized run holds seed_<n>/ each).
REFERENCE_RUN = selected_seed_run(Path(__file__).resolve().parents[2] / "export" / "reference" / "training_run")


def _run_with(tmp_path: Path, source: Path, files: tuple[str, ...]) -> Path:
    """A copy of run `source` holding only its `.hydra/` and `files`."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    shutil.copytree(source / ".hydra", tmp_path / ".hydra")
    for name in files:
        shutil.copyfile(source / name, tmp_path / name)
    return tmp_path


def test_the_average_candidate_is_the_mean_of_the_best_and_final_actors(tiny_training_run, tmp_path):
    run = _run_with(tmp_path / "run", tiny_training_run, ("best.pt", "actor.pt"))
    assert [path.name for path in candidates(run)] == ["best.pt", "actor.pt", AVERAGE_FILE]
    best, final, average = (checkpoint.load(run / name) for name in ("best.pt", "actor.pt", AVERAGE_FILE))
    for name, weight in average["actor"].items():
        torch.testing.assert_close(weight, (best["actor"][name] + final["actor"][name]) / 2, rtol=0, atol=1e-7)
    assert average["frames"] == max(best["frames"], final["frames"])
    assert average["algo"] == final["algo"]


def test_a_run_with_one_actor_file_has_no_average(tiny_training_run, tmp_path):
    run = _run_with(tmp_path / "run", tiny_training_run, ("actor.pt",))
    assert candidates(run) == [run / "actor.pt"]
    assert not (run / AVERAGE_FILE).exists()


def test_a_distilled_actor_beside_them_is_one_more_candidate(tiny_training_run, tmp_path):
    run = _run_with(tmp_path / "run", tiny_training_run, ("best.pt", "actor.pt"))
    shutil.copyfile(run / "actor.pt", run / DISTILLED_FILE)
    assert [path.name for path in candidates(run)] == ["best.pt", "actor.pt", AVERAGE_FILE, DISTILLED_FILE]


def test_actors_of_different_networks_are_not_averaged(tiny_training_run, tmp_path):
    run = _run_with(tmp_path / "run", tiny_training_run, ("best.pt", "actor.pt"))
    payload = checkpoint.load(run / "actor.pt")
    payload["algo"] = payload["algo"] | {"hidden_sizes": [32, 32]}
    checkpoint.atomic_save(payload, run / "actor.pt")
    with pytest.raises(SelectionError, match="trained with different `algo` configs"):
        average_actor_files([run / "best.pt", run / "actor.pt"])


def test_a_vectorized_run_is_judged_seed_by_seed_in_seed_order(tmp_path):
    for seed in (10, 2, 0):
        (tmp_path / f"seed_{seed}").mkdir()
    assert [path.name for path in seed_run_directories(tmp_path)] == ["seed_0", "seed_2", "seed_10"]


def test_a_directory_without_actors_is_one_clear_error(tmp_path):
    with pytest.raises(SelectionError, match=r"neither a run directory \(best.pt, actor.pt\) nor a vectorized run"):
        seed_run_directories(tmp_path)
    with pytest.raises(SelectionError, match=f"{SELECTION_FILE}: missing"):
        selected_actor(tmp_path)


def test_the_selection_ships_the_robust_actor_and_gates_out_one_that_cannot_balance(tiny_training_run, tmp_path):
    # seed_0: a 384-frame actor (it swings nothing up); seed_1: the shipped reference's best.pt.
    _run_with(tmp_path / "seed_0", tiny_training_run, ("best.pt",))
    _run_with(tmp_path / "seed_1", REFERENCE_RUN, ("best.pt",))
    selected = select_actor(tmp_path, episodes=4, seed=1, min_nominal_success=0.75, progress=lambda line: None)
    assert selected == tmp_path / "seed_1" / SELECTED_FILE
    assert selected.read_bytes() == (tmp_path / "seed_1" / "best.pt").read_bytes()
    assert selected_actor(tmp_path) == selected
    assert selected_seed_run(tmp_path) == tmp_path / "seed_1", "its config, logs and agent.pt"
    record = json.loads((tmp_path / SELECTION_FILE).read_text())
    assert record["seed"] == 1 and record["episodes"] == 4
    by_path = {Path(entry["path"]).parent.name: entry for entry in record["candidates"]}
    # below the nominal gate it cannot be selected, so it is not flown on the scored conditions at all
    assert by_path["seed_0"]["nominal"] == 0.0
    assert by_path["seed_0"]["scored"] == {} and by_path["seed_0"]["score"] is None
    assert by_path["seed_1"]["nominal"] == 1.0 and by_path["seed_1"]["score"] > 0.0
    assert set(by_path["seed_1"]["scored"]) == {"realistic", "stress"}


def test_no_candidate_that_balances_is_one_clear_error(tiny_training_run, tmp_path):
    _run_with(tmp_path, tiny_training_run, ("best.pt",))
    with pytest.raises(SelectionError, match="no candidate reaches 99 % success with ideal sensors"):
        select_actor(tmp_path, episodes=2, seed=1, progress=lambda line: None)
    assert not (tmp_path / SELECTED_FILE).exists() and not (tmp_path / SELECTION_FILE).exists()


def test_a_run_is_judged_on_the_plant_it_trained_on(tmp_path):
    # the seed_rip reference's actor in a run whose saved config says it trained on the QUBE: judged there, it
    # cannot balance (a selection on seed_rip would ship it to a QUBE user)
    run = _run_with(tmp_path, REFERENCE_RUN, ("best.pt",))
    saved = OmegaConf.load(run / ".hydra" / "config.yaml")
    saved.plant = compose_config(["plant=qube_servo2"]).plant
    OmegaConf.save(saved, run / ".hydra" / "config.yaml")
    with pytest.raises(SelectionError, match="no candidate reaches 99 % success with ideal sensors"):
        select_actor(run, episodes=4, seed=1, progress=lambda line: None)
    selected = select_actor(run, episodes=4, seed=1, plant="seed_rip", progress=lambda line: None)
    assert selected == run / SELECTED_FILE
    assert json.loads((run / SELECTION_FILE).read_text())["plant"] == "seed_rip"
