"""setuptools hook: a wheel carries the repository's `conf/`, `firmware/` (sources, not builds) and the
shipped reference policy under `rip_torchrl/_bundled/`, where `rip_torchrl.resources` finds them when the
package is installed outside a checkout. Everything else is in pyproject.toml."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
# The folders rip_torchrl/resources.py looks up in an installed package, with what of each is shipped.
REFERENCE_FILES = (
    "README.md",
    "manifest.json",
    "actor.onnx",
    "actor_int8.json",
    "actor_int8_qdq.onnx",
    "rip_policy.h",
    "rip_policy_*.c",
)
BUNDLED = {
    "conf": ("**/*.yaml",),
    "firmware": ("Makefile", "PROTOCOL.md", "core/*", "boards/**/*", "tests/*", "tools/*"),
    "export/reference": REFERENCE_FILES,
    "export/reference_qube_servo2": REFERENCE_FILES,
}


class BuildPyWithBundledFiles(build_py):
    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads the checkout itself
            return
        for folder, patterns in BUNDLED.items():
            for pattern in patterns:
                for source in sorted((ROOT / folder).glob(pattern)):
                    if source.is_file():
                        target = Path(self.build_lib) / "rip_torchrl" / "_bundled" / source.relative_to(ROOT)
                        self.mkpath(str(target.parent))
                        self.copy_file(str(source), str(target))


setup(cmdclass={"build_py": BuildPyWithBundledFiles})
