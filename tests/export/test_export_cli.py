"""`rip-export` end to end through its CLI, and the errors a user meets first."""

import json
import os
import re
import shutil

import pytest
from hydra.errors import ConfigCompositionException

from rip_torchrl.config import ConfigError
from rip_torchrl.evaluation.policies import PolicyError
from rip_torchrl.export.cli import check_out_per_job, run_export
from rip_torchrl.export.rollouts import matches_reference
from rip_torchrl.interface.manifest import sha256_of
from tests.export.conftest import (
    SHORT_EPISODES,
    export_config,
    make_run_directory,
    run_export_cli,
    save_actor_checkpoint,
)

EXPECTED_FILES = {
    "actor.onnx",
    "actor_int8.json",
    "actor_int8_qdq.onnx",
    "rip_policy.h",
    "rip_policy_f32.c",
    "rip_policy_q8.c",
    "manifest.json",
}


def test_cli_writes_every_file_and_a_manifest_whose_checks_pass(exported):
    assert set(os.listdir(exported)) >= EXPECTED_FILES
    assert not [name for name in os.listdir(exported) if ".tmp" in name], "a temporary file was left behind"
    manifest = json.loads((exported / "manifest.json").read_text())
    assert manifest["source"]["plant"] == "seed_rip" and manifest["source"]["layer_sizes"] == [7, 64, 64, 1]
    assert manifest["calibration"]["observations"] == 10_000
    for name, entry in manifest["files"].items():
        assert (exported / name).stat().st_size == entry["bytes"], name
    failed = [check for check in manifest["checks"] if not check["passed"]]
    assert not failed, failed
    parity = manifest["parity"]
    assert parity["onnx_vs_pytorch"]["max_abs"] <= 1e-5 and parity["c_f32_vs_pytorch"]["max_abs"] <= 1e-5
    assert parity["c_q8_vs_int8_reference_mismatches"] == 0
    for name in ("rip_policy_f32.c", "rip_policy_q8.c"):
        footprint = manifest["footprint_cortex_m4"][name]
        assert footprint["flash"] >= footprint["rodata"] > 0, footprint
    assert manifest["source"]["groups_differing_from_training"] == []
    assert manifest["training"]["scalars"]["eval/return"] == {"last_step": 20000, "last": 310.25, "max": 310.25}
    assert (exported / "train_config.yaml").read_text().count("episode_time: 1.0") == 1
    closed_loop = manifest["closed_loop"]
    assert closed_loop["episodes"] == 4
    for name in ("pytorch", "onnx", "int8_reference", "c_f32", "c_q8", "onnx_qdq"):
        assert 0.0 <= closed_loop[name]["success_rate"] <= 1.0, name


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """Overrides for in-process exports that fail before any rollout."""
    return (f"out={tmp_path_factory.mktemp('never_written')}", SHORT_EPISODES)


def test_a_missing_checkpoint_names_the_path(tmp_path, quick):
    missing = tmp_path / "nothing" / "actor.pt"
    with pytest.raises(PolicyError, match=re.escape(f"{missing}: no such file or run directory")):
        run_export(export_config(f"checkpoint={missing}", *quick))


def test_a_run_directory_without_checkpoints_says_which_files_it_looked_for(tmp_path, quick):
    with pytest.raises(PolicyError, match=r"holds none of best\.pt, actor\.pt, last\.pt"):
        run_export(export_config(f"checkpoint={tmp_path}", *quick))


def test_a_checkpoint_of_the_wrong_architecture_names_the_file_and_the_mismatch(tmp_path, quick):
    wrong = save_actor_checkpoint(tmp_path / "actor.pt", hidden_sizes=(32, 32), algo_hidden_sizes=(64, 64))
    with pytest.raises(PolicyError, match=r"actor\.pt: the saved actor does not fit .* \[64, 64\]") as error:
        run_export(export_config(f"checkpoint={wrong}", *quick))
    assert "size mismatch" in str(error.value)


def test_a_plant_other_than_the_training_runs_is_refused_with_the_fix(tmp_path, quick):
    checkpoint = make_run_directory(tmp_path, "plant=qube_servo2")
    with pytest.raises(ConfigError, match=r"trained on plant 'qube_servo2' .* pass plant=qube_servo2"):
        run_export(export_config(f"checkpoint={checkpoint}", *quick))


def test_a_file_that_is_not_a_checkpoint_is_refused(tmp_path, quick):
    junk = tmp_path / "actor.pt"
    junk.write_text("not a checkpoint")
    with pytest.raises(PolicyError, match="cannot read checkpoint"):
        run_export(export_config(f"checkpoint={junk}", *quick))


def test_config_mistakes_name_the_key(actor_checkpoint, quick):
    with pytest.raises(ConfigError, match="checkpoint: required"):
        run_export(export_config(*quick))
    with pytest.raises(ConfigError, match=r"export.observations = 'many': expected int"):
        run_export(export_config(f"checkpoint={actor_checkpoint}", "export.observations=many", *quick))
    with pytest.raises(ConfigError, match="opset = 13: must be >= 17"):
        run_export(export_config(f"checkpoint={actor_checkpoint}", "export.opset=13", *quick))
    with pytest.raises(ConfigCompositionException, match="observationz"):
        export_config(f"checkpoint={actor_checkpoint}", "export.observationz=5", *quick)


def test_the_cli_reports_an_error_in_one_line_and_exits_non_zero(tmp_path):
    result = run_export_cli(f"checkpoint={tmp_path / 'missing.pt'}", f"out={tmp_path / 'out'}")
    assert result.returncode != 0
    assert f"rip-export: error: checkpoint = {tmp_path / 'missing.pt'}: no such file" in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_multirun_whose_jobs_share_one_out_is_refused_before_any_export(tmp_path, actor_checkpoint):
    result = run_export_cli("-m", f"checkpoint={actor_checkpoint}", f"out={tmp_path / 'out'}", "seed=0,1")
    assert result.returncode != 0
    assert f"rip-export: error: out = {tmp_path / 'out'}: every job of this multirun (-m) would overwrite it" in (
        result.stderr
    )
    assert not (tmp_path / "out").exists()


def test_an_out_that_cannot_be_written_is_refused_before_any_work(actor_checkpoint, tmp_path):
    (tmp_path / "a_file").write_text("")
    result = run_export_cli(f"checkpoint={actor_checkpoint}", f"out={tmp_path / 'a_file' / 'export'}")
    assert result.returncode != 0
    assert result.stderr.strip().splitlines()[-1] == (
        f"rip-export: error: out = {tmp_path / 'a_file' / 'export'}: cannot write there ({tmp_path / 'a_file'} is "
        "not a directory)"
    )
    assert "closed-loop observations" not in result.stdout


def test_a_multirun_out_per_job_is_accepted():
    check_out_per_job(["checkpoint=a", "out=exports/${hydra:job.num}"], multirun=True)
    check_out_per_job(["checkpoint=a", "out=exports"], multirun=False)


def test_an_interrupted_re_export_leaves_the_previous_set_whole(exported, tmp_path, monkeypatch):
    out = tmp_path / "reference"
    shutil.copytree(exported, out)
    (out / "README.md").write_text("the user's notes\n")
    manifest = json.loads((out / "manifest.json").read_text())
    other_actor = make_run_directory(tmp_path / "other_run", SHORT_EPISODES)
    save_actor_checkpoint(other_actor, seed=1)

    def killed(*args, **kwargs):
        raise RuntimeError("killed after actor.onnx, before the int8 model")

    monkeypatch.setattr("rip_torchrl.export.cli.calibrate", killed)
    with pytest.raises(RuntimeError, match="killed"):
        run_export(export_config(f"checkpoint={other_actor}", f"out={out}", SHORT_EPISODES, "export.observations=1000"))
    for name, entry in manifest["files"].items():
        assert sha256_of(out / name) == entry["sha256"], f"{name} is not the one its manifest.json lists"
    assert (out / "README.md").read_text() == "the user's notes\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["other_run", "reference"]


@pytest.mark.parametrize(
    ("success_rate", "swing_up_time", "matches"),
    [(0.80, 2.00, True), (0.82, 2.15, True), (0.83, 2.00, False), (0.80, 2.25, False), (0.80, None, False)],
)
def test_a_variant_matches_the_pytorch_actor_within_the_tolerances(success_rate, swing_up_time, matches):
    reference = {"success_rate": 0.80, "swing_up_time_median_s": 2.00}
    variant = {"success_rate": success_rate, "swing_up_time_median_s": swing_up_time}
    assert matches_reference(variant, reference, success_tolerance=0.02, time_tolerance=0.1) is matches
