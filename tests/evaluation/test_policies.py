"""One policy interface for checkpoints, exported files and the baseline; clear errors for bad files."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper
from tensordict import TensorDict

from rip_torchrl.config import compose_config
from rip_torchrl.control.baseline import EnergySwingUpLQR
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.cli import compose_eval_config, evaluate
from rip_torchrl.evaluation.policies import PolicyError, infer_policy_kind, load_policy
from rip_torchrl.export.c_codegen import (
    FLOAT_SOURCE_NAME,
    HEADER_NAME,
    PolicyConstants,
    render_float_source,
    render_header,
)
from rip_torchrl.export.int8.calibration import quantize_mlp
from rip_torchrl.export.onnx_export import export_float_onnx
from rip_torchrl.export.source import load_actor_source
from rip_torchrl.rl.agents import UPRIGHT_AT_REST
from rip_torchrl.rl.checkpoint import atomic_save


@pytest.fixture(scope="module")
def env():
    return make_env(compose_config(), batch_size=(64,), seed=0)


@pytest.fixture(scope="module")
def observations(env) -> TensorDict:
    """Observations the env really produces: 64 resets and 49 random-action steps from each."""
    rollout = env.rollout(50, break_when_any_done=False)
    return TensorDict({"observation": rollout["observation"].reshape(-1, 7)}, batch_size=[64 * 50])


def actions(policy, observations: TensorDict) -> torch.Tensor:
    return policy(observations.clone())


def test_checkpoint_from_run_dir_actor_pt_and_last_pt_is_the_trained_actor(env, observations, tiny_training_run):
    from_run = load_policy("checkpoint", tiny_training_run, env)
    assert from_run.name.endswith("best.pt")
    final, last = (load_policy("checkpoint", tiny_training_run / name, env) for name in ("actor.pt", "last.pt"))
    # rip-train writes last.pt and actor.pt from the same final networks: the loss module's copy of
    # the actor and the saved actor must act identically.
    torch.testing.assert_close(actions(final, observations), actions(last, observations), rtol=0, atol=0)
    action = actions(final, observations)
    assert action.shape == (64 * 50, 1) and bool((action.abs() <= 1).all())
    assert action.std() > 0, "the actor ignores its observation"


@pytest.mark.parametrize("run", ["tiny_training_run", "tiny_zero_at_upright_run"])
def test_exported_onnx_int8_and_c_act_like_the_checkpoint(env, observations, run, request, tmp_path):
    """Also for the actor shifted to 0 V at the goal, which the export writes as one plain MLP."""
    tiny_training_run = request.getfixturevalue(run)
    source = load_actor_source(tiny_training_run, env)
    onnx_path = tmp_path / "actor.onnx"
    onnx_path.write_bytes(export_float_onnx(source.network, opset=18, metadata={}).SerializeToString())
    constants = PolicyConstants("seed_rip", 0.005, 24.0, source.checkpoint_sha256)
    (tmp_path / HEADER_NAME).write_text(render_header(source.layer_sizes, constants))
    (tmp_path / FLOAT_SOURCE_NAME).write_text(render_float_source(source.layers, constants))
    int8_path = tmp_path / "actor_int8.json"
    quantize_mlp(source.layers, observations["observation"].numpy()).save(int8_path)

    reference = actions(load_policy("checkpoint", tiny_training_run, env), observations)
    for kind, path, tolerance in (("onnx", onnx_path, 1e-5), ("c", tmp_path / FLOAT_SOURCE_NAME, 1e-5),
                                  ("int8", int8_path, 0.05)):  # fmt: skip
        exported = actions(load_policy(kind, path, env), observations)
        error = (exported - reference).abs().max().item()
        assert exported.shape == reference.shape and error <= tolerance, f"{kind}: max |action error| {error:.2e}"
    goal = torch.tensor([UPRIGHT_AT_REST])
    with torch.no_grad():
        assert (source.network(goal).abs().item() < 1e-6) == (run == "tiny_zero_at_upright_run")


def test_onnx_with_the_wrong_input_shape_is_a_clear_error(env, tmp_path):
    # A valid ONNX actor, `observation` [N, 5] -> `action` [N, 1], for an observation with 5 entries.
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["observation", "weight"], ["action"])],
        "five_inputs",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["N", 5])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", 1])],
        [numpy_helper.from_array(np.ones((5, 1), dtype=np.float32), "weight")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    onnx.checker.check_model(model)
    wrong = tmp_path / "five_inputs.onnx"
    wrong.write_bytes(model.SerializeToString())
    with pytest.raises(PolicyError, match=r"five_inputs.onnx: the policy does not take observations float32 \[N, 7\]"):
        load_policy("onnx", wrong, env)


def test_checkpoint_with_the_wrong_input_shape_is_a_clear_error(env, tiny_training_run, tmp_path):
    saved = torch.load(tiny_training_run / "actor.pt", weights_only=False)
    saved["actor"]["module.0.0.weight"] = torch.zeros(64, 5)  # a first layer for 5 inputs instead of 7
    atomic_save(saved, tmp_path / "actor.pt")
    with pytest.raises(PolicyError, match=r"actor.pt: the saved actor does not fit .* observation \[N, 7\]"):
        load_policy("checkpoint", tmp_path / "actor.pt", env)


@pytest.mark.parametrize(
    ("kind", "make", "message"),
    [
        ("checkpoint", lambda path: path.mkdir(), "holds none of best.pt, actor.pt, last.pt"),
        ("checkpoint", lambda path: torch.save({"weights": 1}, path), "not a rip-train checkpoint"),
        ("checkpoint", lambda path: path.write_text("not a torch file"), "cannot read checkpoint"),
        ("onnx", lambda path: path.write_text("not onnx"), r"not an ONNX model \(it does not parse as one\)$"),
        ("onnx", None, "no such file or directory"),
    ],
)
def test_bad_policy_files_are_clear_errors(env, tmp_path, kind, make, message):
    path = tmp_path / "policy_file"
    if make is not None:
        make(path)
    with pytest.raises(PolicyError, match=message):
        load_policy(kind, path, env)


def test_a_file_kind_without_path_is_a_clear_error(env):
    with pytest.raises(PolicyError, match="policy = onnx: give the file with path=<file>"):
        load_policy("onnx", None, env)


def test_baseline_reads_what_the_sensors_report():
    coarse = make_env(compose_config(["env.sensors.counts_per_revolution=64"]), batch_size=(16,), seed=0)
    policy = load_policy("baseline", None, coarse)
    td = coarse.reset()
    base = coarse.base_env
    controller = EnergySwingUpLQR(base.plant, base.period, base.simulator)
    measured = torch.cat([td[key] for key in ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity")]
                         + [td["state"][..., 4:5]], dim=-1)  # fmt: skip
    torch.testing.assert_close(policy(td), controller(measured))
    assert not torch.allclose(policy(td), controller(td["state"])), "64-count encoders should change the action"
    assert np.isfinite(policy(td).numpy()).all()


def test_a_policy_that_returns_nan_is_one_error_naming_it_and_the_step(tmp_path):
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["observation", "weight"], ["action"])],
        "nan_actor",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["N", 7])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", 1])],
        [numpy_helper.from_array(np.full((7, 1), np.nan, dtype=np.float32), "weight")],
    )
    path = tmp_path / "nan_actor.onnx"
    path.write_bytes(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)]).SerializeToString())
    cfg = compose_eval_config(["policy=onnx", f"path={path}", "episodes=3", "plots.trajectories=false",
                               "plots.animation=false"])  # fmt: skip
    with pytest.raises(
        PolicyError, match=r"nan_actor.onnx: returned a non-finite action at step 0 \(3 of 3 episodes\)"
    ):
        evaluate(cfg, tmp_path / "eval")


@pytest.mark.parametrize(("name", "kind"), [
    (None, "baseline"), ("run_dir", "checkpoint"), ("best.pt", "checkpoint"), ("actor.onnx", "onnx"),
    ("actor_int8_qdq.onnx", "onnx"), ("rip_policy_q8.c", "c"), ("actor_int8.json", "int8"),
])  # fmt: skip
def test_without_policy_the_kind_follows_the_file(tmp_path, name, kind):
    if name == "run_dir":
        (tmp_path / name).mkdir()
    assert infer_policy_kind(None if name is None else tmp_path / name) == kind


def test_a_file_of_no_known_kind_asks_for_policy(tmp_path):
    with pytest.raises(PolicyError, match=r"policy\.txt: cannot tell its policy kind .* give policy=<checkpoint\|"):
        infer_policy_kind(tmp_path / "policy.txt")
