"""Atomic output files, and the training-curve plot's reading of a rip-train run's logs."""

from __future__ import annotations

import json
import math

import pytest
from PIL import Image

from rip_torchrl.evaluation.files import atomic_path, write_json
from rip_torchrl.evaluation.plots import PlotError, plot_training_curve


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "metrics.json"
    write_json(target, {"success": 1.0})
    with pytest.raises(RuntimeError), atomic_path(target) as temporary:
        temporary.write_text('{"success": 0.')
        raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"success": 1.0}
    assert [path.name for path in tmp_path.iterdir()] == ["metrics.json"]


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
