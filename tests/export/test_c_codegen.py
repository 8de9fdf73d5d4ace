"""Generated C: the header's API, parity with PyTorch and the integer reference, Cortex-M4 builds, determinism."""

import os
import re
import shutil
import stat
import tempfile

import numpy as np
import pytest

from rip_torchrl.export.c_codegen import FLOAT_SOURCE_NAME, HEADER_NAME, INT8_SOURCE_NAME
from rip_torchrl.export.cli import run_export
from rip_torchrl.export.runtime import CActor, CPolicyError, Int8Actor
from rip_torchrl.export.toolchain import ToolchainError, cortex_m4_footprint
from rip_torchrl.interface.manifest import header_defines
from tests.export.conftest import SHORT_EPISODES, export_config

C_FILES = (HEADER_NAME, FLOAT_SOURCE_NAME, INT8_SOURCE_NAME)


def test_header_declares_exactly_the_interface_api(exported):
    header = (exported / HEADER_NAME).read_text()
    assert "#define RIP_POLICY_OBS_DIM 7\n" in header
    assert "float rip_policy_act(const float obs[RIP_POLICY_OBS_DIM]);" in header
    macros = header_defines(header)
    assert macros["RIP_POLICY_ACTION_DIM"] == "1"
    assert (macros["RIP_POLICY_HIDDEN_1"], macros["RIP_POLICY_HIDDEN_2"]) == ("64", "64")
    assert float(macros["RIP_POLICY_VOLTAGE_SCALE"].rstrip("f")) == 24.0  # seed_rip motor.max_voltage
    assert float(macros["RIP_POLICY_PERIOD_S"].rstrip("f")) == np.float32(0.005)


def test_sources_are_self_contained_const_arrays_without_allocation(exported):
    for name in (FLOAT_SOURCE_NAME, INT8_SOURCE_NAME):
        source = (exported / name).read_text()
        includes = set(re.findall(r"#include [<\"]([^>\"]+)[>\"]", source))
        assert includes <= {HEADER_NAME, "math.h", "stdint.h"}, f"{name} includes {includes}"
        assert not re.search(r"\b(malloc|calloc|free|static float|static int)\b", source), name
        assert "float rip_policy_act(const float obs[RIP_POLICY_OBS_DIM])" in source
        assert re.findall(r"static const \w+ W0\[", source), f"{name}: weights are not const"


def test_float_c_matches_pytorch_on_closed_loop_observations(exported, closed_loop_obs, torch_actions):
    actions = CActor(exported / FLOAT_SOURCE_NAME)(closed_loop_obs)
    difference = float(np.abs(actions - torch_actions).max())
    print(f"C float (gcc -ffp-contract=off) vs PyTorch on {len(closed_loop_obs)} obs: max |diff| = {difference:.3g}")
    assert difference <= 1e-5, f"max |C f32 - torch| = {difference}"


def test_int8_c_is_bit_exact_with_the_numpy_integer_reference(exported, closed_loop_obs):
    c_actions = CActor(exported / INT8_SOURCE_NAME)(closed_loop_obs)
    reference = Int8Actor(exported)(closed_loop_obs)
    mismatches = int(np.count_nonzero(c_actions.view(np.uint32) != reference.view(np.uint32)))
    assert mismatches == 0, f"{mismatches} of {len(closed_loop_obs)} int8 C actions differ from the reference"


def test_int8_c_handles_out_of_range_and_nan_inputs_like_the_reference(exported):
    extreme = np.array(
        [[1.0, 0.0, 1e6, 0.0, -1.0, -1e6, 1.0], [np.nan, 1.0, 0.0, np.nan, 0.0, np.inf, -np.inf]], np.float32
    )
    c_actions = CActor(exported / INT8_SOURCE_NAME)(extreme)
    assert np.array_equal(c_actions, Int8Actor(exported)(extreme))
    assert np.all(np.abs(c_actions) <= 1.0)


@pytest.mark.parametrize("optimization", [("-O2",), ("-O3", "-funroll-loops"), ("-Os",)])
def test_both_sources_build_warning_free_for_cortex_m4_within_the_weight_budget(exported, optimization):
    float_build = cortex_m4_footprint(exported / FLOAT_SOURCE_NAME, optimization)
    int8_build = cortex_m4_footprint(exported / INT8_SOURCE_NAME, optimization)
    print(f"{' '.join(optimization)}: f32 {float_build.as_dict()}, q8 {int8_build.as_dict()}")
    assert float_build.rodata <= 19 * 1024, f"float weights {float_build.rodata} B > 19 KB"
    # The budget is for weights (and biases); the rodata also holds the requantization
    # multipliers and shifts, the input scales and the tanh table.
    model = Int8Actor(exported).model
    weight_bytes = sum(layer.weight.nbytes + layer.bias.nbytes for layer in model.layers)
    assert weight_bytes <= 6 * 1024, f"int8 model weights + biases {weight_bytes} B > 6 KB"
    assert int8_build.rodata <= weight_bytes + 1024, f"int8 rodata {int8_build.rodata} B"
    assert float_build.data == float_build.bss == int8_build.data == int8_build.bss == 0, "no static RAM"


def test_a_compiler_error_names_the_source(tmp_path, exported):
    broken = tmp_path / FLOAT_SOURCE_NAME
    (tmp_path / HEADER_NAME).write_text((exported / HEADER_NAME).read_text())
    broken.write_text((exported / FLOAT_SOURCE_NAME).read_text().replace("return tanhf(z);", "return tanhf(z)"))
    with pytest.raises(ToolchainError, match=re.escape(FLOAT_SOURCE_NAME)):
        CActor(broken, cache_dir=tmp_path / "cache")
    with pytest.raises(ToolchainError, match=re.escape(FLOAT_SOURCE_NAME)):
        cortex_m4_footprint(broken)


def test_regenerating_from_the_same_checkpoint_gives_byte_identical_files(tmp_path, exported, actor_checkpoint):
    # In process (the `exported` fixture ran the CLI): a fresh env, rollout, quantization and codegen.
    run_export(
        export_config(
            f"checkpoint={actor_checkpoint}",
            f"out={tmp_path}",
            SHORT_EPISODES,
            "export.observations=10000",
            "export.validation_episodes=0",
        )
    )
    for name in (*C_FILES, "actor_int8.json", "actor.onnx", "actor_int8_qdq.onnx"):
        assert (tmp_path / name).read_bytes() == (exported / name).read_bytes(), f"{name} differs on re-export"


def test_compiled_policies_load_only_from_a_private_cache(tmp_path, exported, monkeypatch):
    """A library is loaded (its constructors run) only from a directory and a file this user owns and no one
    else can write: a `.so` planted in a shared temp dir under the expected name is never loaded."""
    monkeypatch.delenv("RIP_TORCHRL_CACHE", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    actor = CActor(exported / FLOAT_SOURCE_NAME)
    default = tmp_path / f"rip_torchrl_cactor_{os.getuid()}"
    assert actor.library_path.parent == default and stat.S_IMODE(default.stat().st_mode) == 0o700

    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    with pytest.raises(PermissionError, match=f"{shared}: .*writable by others"):
        CActor(exported / FLOAT_SOURCE_NAME, cache_dir=shared)

    if os.getuid() != 0:
        pytest.skip("planting another user's file needs root")
    os.chown(actor.library_path, 65534, 65534)
    with pytest.raises(PermissionError, match=f"{actor.library_path}: owned by uid 65534"):
        CActor(exported / FLOAT_SOURCE_NAME)


def test_a_c_policy_of_another_signature_fails_to_build_instead_of_being_called(tmp_path, exported):
    """Every C policy is compiled with the header's `float rip_policy_act(const float obs[7])` included ahead of
    it: a file defining `int rip_policy_act(int)` (which ctypes would call with the wrong ABI) is refused."""
    shutil.copy(exported / HEADER_NAME, tmp_path / HEADER_NAME)
    source = tmp_path / "foreign.c"
    source.write_text("int rip_policy_act(int x) { return x + 1; }\n")
    with pytest.raises(ToolchainError, match=r"conflicting types for .rip_policy_act"):
        CActor(source, cache_dir=tmp_path / "cache")


def test_a_c_policy_that_crashes_is_an_error_naming_the_signal_not_a_dead_process(tmp_path, exported):
    """A foreign C policy runs first in a child process on probe observations: a segfault there is a
    CPolicyError naming the file and the signal, and the caller (rip-eval) lives on to print it."""
    shutil.copy(exported / HEADER_NAME, tmp_path / HEADER_NAME)
    source = tmp_path / "crashing.c"
    source.write_text(
        '#include "rip_policy.h"\n'
        "float rip_policy_act(const float obs[RIP_POLICY_OBS_DIM]) {\n"
        "    volatile float *nowhere = (volatile float *)0;\n"
        "    return obs[0] > 0.5f ? *nowhere : 0.0f;  /* crashes on some observations only */\n"
        "}\n"
    )
    with pytest.raises(CPolicyError, match=r"crashing\.c: the policy crashed \(SIGSEGV\) on a probe observation"):
        CActor(source, cache_dir=tmp_path / "cache")
