"""Atomic output files, and the training-curve plot's reading of a rip-train run's logs."""

from __future__ import annotations

import json
import math

import pytest
from PIL import Image

from rip_torchrl.evaluation.files import atomic_directory, atomic_path, write_json
from rip_torchrl.evaluation.plots import PlotError, plot_training_curve


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "metrics.json"
    write_json(target, {"success": 1.0})
    with pytest.raises(RuntimeError), atomic_path(target) as temporary:
        temporary.write_text('{"success": 0.')
        raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"success": 1.0}
    assert [path.name for path in tmp_path.iterdir()] == ["metrics.json"]


OWNED = ("actor.onnx", "rip_policy.c", "manifest.json", "train_config.yaml")


def old_set(out):
    """An export-like directory: two owned files, a README and a training run that are not the set's."""
    (out / "training_run").mkdir(parents=True)
    (out / "training_run" / "best.pt").write_bytes(b"weights")
    (out / "README.md").write_text("notes\n")
    (out / "actor.onnx").write_text("old actor")
    (out / "train_config.yaml").write_text("old config")
    return out


def test_a_set_written_into_a_directory_replaces_the_owned_files_and_keeps_the_others(tmp_path):
    out = old_set(tmp_path / "reference")
    with atomic_directory(out, OWNED) as staging:
        (staging / "actor.onnx").write_text("new actor")
        (staging / "rip_policy.c").write_text("new source")
    assert sorted(path.name for path in out.iterdir()) == ["README.md", "actor.onnx", "rip_policy.c", "training_run"]
    assert (out / "actor.onnx").read_text() == "new actor"
    assert (out / "README.md").read_text() == "notes\n"
    assert (out / "training_run" / "best.pt").read_bytes() == b"weights"
    assert [path.name for path in tmp_path.iterdir()] == ["reference"], "a staging directory was left behind"


def test_a_set_interrupted_midway_leaves_the_old_set_whole(tmp_path):
    out = old_set(tmp_path / "reference")
    with pytest.raises(RuntimeError), atomic_directory(out, OWNED) as staging:
        (staging / "actor.onnx").write_text("new actor")
        raise RuntimeError("killed before the C sources")
    assert (out / "actor.onnx").read_text() == "old actor"
    assert (out / "train_config.yaml").read_text() == "old config"
    assert [path.name for path in tmp_path.iterdir()] == ["reference"]


def test_a_staging_directory_of_a_dead_process_is_removed_by_the_next_write(tmp_path):
    out = tmp_path / "reference"
    stale = tmp_path / ".reference.staging-999999999"
    stale.mkdir()
    (stale / "actor.onnx").write_text("half a set")
    with atomic_directory(out, OWNED) as staging:
        (staging / "actor.onnx").write_text("new actor")
    assert [path.name for path in tmp_path.iterdir()] == ["reference"]


def test_json_writes_nan_and_inf_as_null(tmp_path):
    write_json(tmp_path / "m.json", {"median": math.nan, "worst": [math.inf, 2.0]})
    assert json.loads((tmp_path / "m.json").read_text()) == {"median": None, "worst": [None, 2.0]}


def test_training_curve_from_a_run_dir(tmp_path, tiny_training_run):
    plot_training_curve(tiny_training_run, tmp_path / "curve.png")
    with Image.open(tmp_path / "curve.png") as image:
        assert image.format == "PNG"


def test_training_curve_without_logged_returns_is_a_clear_error(tmp_path):
    with pytest.raises(PlotError, match="no training returns logged"):
        plot_training_curve(tmp_path, tmp_path / "curve.png")
