"""`rip-eval` end to end: through the real CLI (files written, errors), and through `evaluate` in-process."""

from __future__ import annotations

import csv
import json
import re

import pytest
from PIL import Image

from rip_torchrl.config import ConfigError
from rip_torchrl.evaluation.cli import compose_eval_config, evaluate
from rip_torchrl.evaluation.metrics import ARM_TRAVEL
from rip_torchrl.evaluation.policies import PolicyError
from tests.evaluation.conftest import run_eval

NO_PLOTS = ["plots.trajectories=false", "plots.animation=false"]


def test_cli_evaluates_a_trained_checkpoint_and_writes_metrics_and_plots(tmp_path, tiny_training_run):
    result = run_eval(tmp_path, "policy=checkpoint", f"path={tiny_training_run}", "episodes=3", "env.episode_time=1.0")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "paper" in result.stdout and "2.24" in result.stdout and "0.1823" in result.stdout, result.stdout
    payload = json.loads((tmp_path / "metrics.json").read_text())
    assert payload["policy"] == "checkpoint" and payload["policy_name"].endswith("best.pt")
    assert payload["plant"] == "seed_rip" and payload["episodes"] == 3 and payload["seed"] == 0
    assert len(payload["per_episode"]) == 3
    assert payload["paper"]["swing_up_time"] == 2.24
    assert set(payload["aggregate"]["swing_up_time"]) == {"median", "worst", "episodes"}
    assert not list(tmp_path.glob(".*.tmp*")), "a temporary file was left behind"
    for name in ("trajectories.png", "training_curve.png"):
        with Image.open(tmp_path / name) as image:
            assert image.format == "PNG" and image.size[0] > 400, name
    with Image.open(tmp_path / "swing_up.gif") as animation:
        assert animation.format == "GIF" and animation.n_frames == 21  # 1 s, one frame per 10 periods


def test_cli_missing_policy_file_is_a_clear_error(tmp_path):
    missing = tmp_path / "no_such_actor.onnx"
    result = run_eval(tmp_path / "out", "policy=onnx", f"path={missing}")
    assert result.returncode != 0
    assert f"rip-eval: error: policy = onnx: {missing}: no such file or directory" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("plant", ["seed_rip", "qube_servo2"])
def test_baseline_swings_up_and_balances_every_episode(tmp_path, plant):
    summary = evaluate(compose_eval_config(["policy=baseline", f"plant={plant}", "episodes=8", *NO_PLOTS]), tmp_path)
    report = (
        f"{plant}: success {summary['success']['rate']:.3f}, swing-up median "
        f"{summary['swing_up_time']['median']:.3f} s worst {summary['swing_up_time']['worst']:.3f} s, "
        f"max |theta| {summary['max_abs_arm_angle']['worst']:.3f} rad"
    )
    print(report)
    assert summary["success"]["rate"] == 1.0, report
    assert summary["max_abs_arm_angle"]["worst"] <= ARM_TRAVEL, report
    per_episode = json.loads((tmp_path / "metrics.json").read_text())["per_episode"]
    assert [episode["success"] for episode in per_episode] == [True] * 8


def test_same_seed_same_episodes_other_seed_other_episodes(tmp_path):
    def episodes(seed: int, run: str) -> list[dict]:
        evaluate(compose_eval_config(["episodes=2", f"seed={seed}", "env.episode_time=0.5", *NO_PLOTS]), tmp_path / run)
        return json.loads((tmp_path / run / "metrics.json").read_text())["per_episode"]

    first = episodes(7, "a")
    assert first == episodes(7, "b")
    assert first != episodes(8, "c")


def test_robustness_sweep_writes_csv_and_heatmap(tmp_path):
    cfg = compose_eval_config([
        "sweep=robustness", "sweep.episodes=2", "sweep.parameters=[motor.max_voltage]",
        "sweep.perturbations=[-0.9,0.3]", "sweep.random_ranges=[0.2]", "sweep.counts_per_revolution=[0,2048]",
        "sweep.angle_noise_std=[0.0]", "sweep.action_delays=[0,3]", "env.episode_time=0.5",
    ])  # fmt: skip
    evaluate(cfg, tmp_path)
    with (tmp_path / "robustness.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    described = [(r["group"], r["parameter"], r["perturbation"], r["random_range"], r["counts_per_revolution"],
                  r["action_delay"]) for r in rows]  # fmt: skip
    assert described == [
        ("parameter", "motor.max_voltage", "-0.9", "0.0", "0", "0"),
        ("parameter", "motor.max_voltage", "0.3", "0.0", "0", "0"),
        ("random", "", "0.0", "0.2", "0", "0"),
        ("sensors", "", "0.0", "0.0", "0", "0"),
        ("sensors", "", "0.0", "0.0", "0", "3"),
        ("sensors", "", "0.0", "0.0", "2048", "0"),
        ("sensors", "", "0.0", "0.0", "2048", "3"),
    ], described
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 and r["episodes"] == "2" for r in rows), rows
    effort = {(r["parameter"], r["perturbation"]): float(r["rms_voltage_median"]) for r in rows}
    nominal, weak_supply = effort[("", "0.0")], effort[("motor.max_voltage", "-0.9")]
    # The perturbation reaches the plant: the amplifier now saturates at 2.4 V instead of 24 V.
    assert weak_supply <= 2.4 + 1e-4 < nominal, f"RMS {weak_supply:.3f} V at 2.4 V, {nominal:.3f} V at 24 V"
    with Image.open(tmp_path / "robustness.png") as image:
        assert image.format == "PNG"


def test_success_keeps_the_arm_inside_the_metrics_own_travel_unless_the_user_sets_another(tmp_path):
    """conf/eval.yaml leaves `arm_travel` to the metrics' Table III bound (pi/3) rather than a second copy."""
    for run, overrides in (("default", []), ("narrow", ["arm_travel=0.5"])):
        evaluate(compose_eval_config(["policy=baseline", "episodes=1", "env.episode_time=0.5", *NO_PLOTS, *overrides]),
                 tmp_path / run)  # fmt: skip
    assert json.loads((tmp_path / "default" / "metrics.json").read_text())["arm_travel"] == ARM_TRAVEL
    assert json.loads((tmp_path / "narrow" / "metrics.json").read_text())["arm_travel"] == 0.5


def test_unknown_policy_kind_is_a_clear_error(tmp_path):
    with pytest.raises(PolicyError, match="policy = 'lqr': expected one of checkpoint, onnx, int8, c, baseline"):
        evaluate(compose_eval_config(["policy=lqr", "episodes=1"]), tmp_path)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("episodes=three", "eval.episodes = 'three': expected int, got str"),
        ("episodes=0", "episodes = 0: must be >= 1"),
        ("arm_travel=0", "arm_travel = 0: must be > 0 rad"),
        ("plots.max_episodes=many", "plots.max_episodes = 'many': expected int"),
        ("sweep.parameters=[pendulum.mas]", "sweep: parameters: unknown key(s) pendulum.mas"),
        ("sweep.perturbations=[-1.0]", "perturbations: -1.0 would make a parameter <= 0"),
    ],
)
def test_config_mistakes_are_clear_errors(tmp_path, override, message):
    overrides = ["sweep=robustness", override] if override.startswith("sweep.") else [override]
    with pytest.raises(ConfigError, match=re.escape(message)):
        evaluate(compose_eval_config(overrides), tmp_path)
