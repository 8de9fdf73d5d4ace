"""Protocol fuzz on the firmware's decoder (firmware/tests/fuzz.c): 200k random and mutated frames, no crash,
no frame accepted with a bad CRC, every dropped frame counted exactly once."""

from __future__ import annotations

import re
import subprocess

from tests.firmware.conftest import build_dir

FRAMES = 200_000
SUMMARY = re.compile(r"fuzz: (\d+) frames fed, (\d+) accepted, (\d+) crc errors, (\d+) truncated, (\d+) oversized, "
                     r"(\d+) unknown, (\d+) accepted with a bad CRC, (\d+) accepted but not canonical")  # fmt: skip


def test_decoder_survives_fuzzing(firmware_builds):
    result = subprocess.run([str(build_dir("host", "f32") / "fuzz"), str(FRAMES), "2026"], capture_output=True,
                            text=True, timeout=120)  # fmt: skip
    print(result.stdout.strip())
    summary = SUMMARY.search(result.stdout)
    assert summary, result.stdout + result.stderr
    fed, accepted, crc, truncated, oversized, unknown, bad_crc, non_canonical = map(int, summary.groups())
    assert result.returncode == 0, "an invariant failed (see the line above)"
    assert fed >= 100_000
    assert bad_crc == 0 and non_canonical == 0
    assert accepted + crc + truncated + oversized + unknown == fed
    # Every kind of rejection was exercised.
    assert min(accepted, crc, truncated, oversized, unknown) > 1000
