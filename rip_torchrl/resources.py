"""Where the files rip_torchrl ships beside its code live: the Hydra configs (`conf/`), the firmware
sources (`firmware/`) and the shipped reference policies (`export/reference/`, `export/reference_<plant>/`).

In a source checkout (editable install or not installed) they are the repository's own folders, and
firmware builds go to `firmware/build/` as `make -C firmware` puts them. An installed wheel holds a copy
of the three under `rip_torchrl/_bundled/` in the same layout (setup.py's `build_py`), and builds firmware
in the user's cache instead of in site-packages.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
_CHECKOUT_DIR = PACKAGE_DIR.parent
BUNDLED_DIR = PACKAGE_DIR / "_bundled"
IS_CHECKOUT = (_CHECKOUT_DIR / "pyproject.toml").is_file() and (_CHECKOUT_DIR / "firmware" / "Makefile").is_file()
RESOURCE_ROOT = _CHECKOUT_DIR if IS_CHECKOUT else BUNDLED_DIR
CONFIG_DIR = RESOURCE_ROOT / "conf"
PLANT_CONFIG_DIR = CONFIG_DIR / "plant"
FIRMWARE_DIR = RESOURCE_ROOT / "firmware"


def reference_policy_dir(plant: str) -> Path:
    """The shipped reference policy of `plant`: `export/reference/` for seed_rip (INTERFACES.md), else
    `export/reference_<plant>/` (what `make reference REFERENCE_PLANT=<plant>` writes)."""
    return RESOURCE_ROOT / "export" / ("reference" if plant == "seed_rip" else f"reference_{plant}")


REFERENCE_POLICY_DIR = reference_policy_dir("seed_rip")


def _firmware_build_dir() -> Path:
    if IS_CHECKOUT:
        return FIRMWARE_DIR / "build"
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "rip_torchrl" / "firmware-build"


FIRMWARE_BUILD_DIR = _firmware_build_dir()
"""Where `make -C firmware BUILD=...` writes images, generated headers and the random policy."""
