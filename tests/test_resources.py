"""A non-editable install works outside the checkout: the wheel carries the configs, the firmware sources
and the reference policy (rip_torchrl.resources), and builds firmware in the user's cache."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rip_torchrl.resources import CONFIG_DIR, FIRMWARE_DIR, IS_CHECKOUT, REFERENCE_POLICY_DIR, RESOURCE_ROOT

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 600  # s: a guard against a hung build, not a measurement


def test_a_checkout_reads_its_own_folders() -> None:
    assert IS_CHECKOUT and RESOURCE_ROOT == ROOT
    assert (CONFIG_DIR, FIRMWARE_DIR, REFERENCE_POLICY_DIR) == (
        ROOT / "conf",
        ROOT / "firmware",
        ROOT / "export/reference",
    )


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """The wheel `pip wheel .` builds, installed into a directory of its own; the environment to run it."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"  # a copy, so the build's build/ and egg-info stay out of the checkout
    skipped = (".git", ".venv", "build", "outputs", "multirun", "*.egg-info", "__pycache__", "*.pt", "*.npz")
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*skipped))
    pip = [sys.executable, "-m", "pip"]
    subprocess.run([*pip, "wheel", str(source), "--no-deps", "--no-build-isolation", "-q", "-w", str(work / "dist")],
                   check=True, timeout=TIMEOUT, capture_output=True)  # fmt: skip
    (wheel,) = (work / "dist").glob("rip_torchrl-*.whl")
    site = work / "site"
    subprocess.run([*pip, "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, timeout=TIMEOUT, capture_output=True)  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(site), "XDG_CACHE_HOME": str(work / "cache"), "OMP_NUM_THREADS": "1"}
    return wheel, env


def _run(code: str, env: dict[str, str], cwd: Path) -> str:
    result = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True,
                            timeout=TIMEOUT)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def test_the_wheel_carries_the_sources_but_no_builds(installed) -> None:
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    bundled = [name for name in names if name.startswith("rip_torchrl/_bundled/")]
    for expected in ("conf/config.yaml", "conf/plant/seed_rip.yaml", "firmware/Makefile", "firmware/core/rip_app.c",
                     "firmware/tools/size_budget.sh", "export/reference/rip_policy.h",
                     "export/reference_qube_servo2/rip_policy_q8.c"):  # fmt: skip
        assert f"rip_torchrl/_bundled/{expected}" in bundled
    assert not [name for name in bundled if "/build/" in name or name.endswith((".pt", ".npz"))]


def test_the_installed_package_composes_configs_builds_envs_and_firmware(installed, tmp_path) -> None:
    _, env = installed
    out = _run(
        "import gymnasium, rip_torchrl.resources as r, rip_torchrl.envs.gym_env\n"
        "from rip_torchrl.config import compose_config\n"
        "from rip_torchrl.hil.build import build_image, default_policy_dir\n"
        "print(r.RESOURCE_ROOT)\n"
        "print(compose_config(['plant=qube_servo2']).plant.name)\n"
        "print(gymnasium.make('rip_torchrl/SwingUp-v0').reset(seed=0)[0].shape)\n"
        "print(default_policy_dir())\n"
        "print(build_image('qemu', 'q8', default_policy_dir()))\n",
        env,
        tmp_path,
    )
    root, plant, shape, policy_dir, image = out.split("\n")[:5]
    site = Path(env["PYTHONPATH"])
    assert Path(root) == site / "rip_torchrl" / "_bundled"
    assert (plant, shape) == ("qube_servo2", "(7,)")
    assert Path(policy_dir) == Path(root) / "export" / "reference"
    assert Path(image) == Path(env["XDG_CACHE_HOME"]) / "rip_torchrl" / "firmware-build" / "qemu-q8" / "firmware.elf"
    assert Path(image).is_file()
    assert not (site / "rip_torchrl" / "_bundled" / "firmware" / "build").exists()


def test_the_installed_rip_train_composes_its_config(installed, tmp_path) -> None:
    _, env = installed
    result = subprocess.run([sys.executable, "-m", "rip_torchrl.train", "--cfg", "job", "plant=qube_servo2"], env=env,
                            cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "name: qube_servo2" in result.stdout
