"""The manifest check a firmware build runs on its policy directory: every file it compiles is the one the
export's manifest.json lists, and anything else is one line naming the file."""

from __future__ import annotations

import json

import pytest

from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.interface.manifest import constants_mismatch, main, mismatches, sha256_of


def export_set(directory, plant="seed_rip", period_s="0.005", voltage_scale="24.0"):
    directory.mkdir()
    (directory / "rip_policy.h").write_text("#define RIP_POLICY_OBS_DIM 7\n")
    (directory / "rip_policy_f32.c").write_text("float rip_policy_act(const float *x) { return x[0]; }\n")
    files = {name: {"sha256": sha256_of(directory / name)} for name in ("rip_policy.h", "rip_policy_f32.c")}
    source = {"plant": plant, "period_s": period_s, "voltage_scale": voltage_scale}
    (directory / "manifest.json").write_text(json.dumps({"files": files, "source": source}))
    return directory


def test_an_exported_set_matches(tmp_path):
    assert mismatches(export_set(tmp_path / "policy"), ["rip_policy.h", "rip_policy_f32.c"]) == []


def test_an_edited_file_is_named(tmp_path):
    policy = export_set(tmp_path / "policy")
    (policy / "rip_policy.h").write_text("#define RIP_POLICY_OBS_DIM 8\n")
    (problem,) = mismatches(policy, ["rip_policy.h", "rip_policy_f32.c"])
    assert problem.startswith(f"{policy / 'rip_policy.h'}: sha256 ") and "differs from manifest.json's" in problem


def test_a_file_the_manifest_does_not_list_and_a_missing_one_are_named(tmp_path):
    policy = export_set(tmp_path / "policy")
    (policy / "rip_policy_f32.c").unlink()
    assert mismatches(policy, ["rip_policy_f32.c", "rip_policy_q8.c"]) == [
        f"{policy / 'rip_policy_f32.c'}: missing (listed in manifest.json)",
        f"{policy / 'rip_policy_q8.c'}: not listed in manifest.json",
    ]


def test_a_directory_without_a_manifest_or_with_a_foreign_one_is_refused(tmp_path):
    (tmp_path / "bare").mkdir()
    assert mismatches(tmp_path / "bare", ["rip_policy.h"])[0].endswith("no manifest: export the policy with rip-export "
                                                                       "(or use POLICY_DIR of one)")  # fmt: skip
    (tmp_path / "bare" / "manifest.json").write_text("[1, 2]")
    assert "not a rip-export manifest" in mismatches(tmp_path / "bare", ["rip_policy.h"])[0]


def test_the_command_exits_non_zero_with_one_line_per_problem(tmp_path, capsys):
    policy = export_set(tmp_path / "policy")
    (policy / "rip_policy_f32.c").write_text("edited\n")
    with pytest.raises(SystemExit) as exit_:
        main([str(policy), "rip_policy.h", "rip_policy_f32.c"])
    assert exit_.value.code == 1
    assert capsys.readouterr().err.count("\n") == 1


def constants_header(tmp_path, plant):
    path = tmp_path / f"rip_constants_{plant}.h"
    path.write_text(FirmwareConstants.from_config(firmware_config([f"plant={plant}"])).header())
    return path


def test_a_policy_agrees_with_constants_of_its_period_and_voltage_whatever_the_plant_is_called(tmp_path):
    # an identified rig's plant file has its own name and the supply voltage the policy was trained with
    assert constants_mismatch(export_set(tmp_path / "policy", plant="my_rig"), constants_header(tmp_path, "seed_rip")) \
        is None  # fmt: skip


def test_a_policy_for_another_voltage_or_period_than_the_constants_is_one_line_naming_both(tmp_path):
    policy = export_set(tmp_path / "policy")
    assert constants_mismatch(policy, constants_header(tmp_path, "qube_servo2")) == (
        f"{policy / 'manifest.json'}: exported for plant seed_rip (period 0.005 s, 24 V per unit action), the "
        "firmware's constants are for plant qube_servo2 (period 0.005 s, 12 V): export the policy for this plant, "
        "or build with its POLICY_DIR"
    )
    slower = export_set(tmp_path / "slower", period_s="0.01")
    assert "(period 0.01 s, 24 V per unit action)" in constants_mismatch(slower, constants_header(tmp_path, "seed_rip"))


def test_the_command_checks_the_constants_after_the_files(tmp_path, capsys):
    policy = export_set(tmp_path / "policy")
    with pytest.raises(SystemExit):
        main([str(policy), "rip_policy.h", "--constants", str(constants_header(tmp_path, "qube_servo2"))])
    assert capsys.readouterr().err.startswith(f"policy check: {policy / 'manifest.json'}: exported for plant seed_rip")
    main([str(policy), "rip_policy.h", "--constants", str(constants_header(tmp_path, "seed_rip"))])
