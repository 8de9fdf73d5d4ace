"""Checkpoint files: written atomically, read without running code from the file."""

from __future__ import annotations

import pytest
import torch

from rip_torchrl.rl import checkpoint


class _RunsCode:
    """A pickle that calls a function of the reader's choosing when it is loaded."""

    def __reduce__(self):
        return (exec, ("import pathlib; pathlib.Path(__import__('os').environ['RIP_MARKER']).write_text('ran')",))


def test_a_checkpoint_round_trips_tensors_numbers_and_strings(tmp_path):
    payload = {"actor": {"weight": torch.ones(2, 2)}, "frames": 10, "algo": {"name": "td3", "tau": 0.01}}
    checkpoint.atomic_save(payload, tmp_path / "last.pt")
    loaded = checkpoint.load(tmp_path / "last.pt")
    assert torch.equal(loaded["actor"]["weight"], torch.ones(2, 2)) and loaded["algo"]["name"] == "td3"


def test_a_crafted_checkpoint_is_refused_without_running_its_code(tmp_path, monkeypatch):
    marker = tmp_path / "marker"
    monkeypatch.setenv("RIP_MARKER", str(marker))
    crafted = tmp_path / "best.pt"
    torch.save({"actor": _RunsCode()}, crafted)
    with pytest.raises(checkpoint.CheckpointError, match=f"^{crafted}: not a checkpoint this project wrote"):
        checkpoint.load(crafted)
    assert not marker.exists(), "loading must not run code from the file"


def test_a_file_that_is_not_a_torch_file_is_named(tmp_path):
    (tmp_path / "last.pt").write_text("not a torch file")
    with pytest.raises(checkpoint.CheckpointError, match=r"last\.pt: cannot read checkpoint \(not a torch file\)$"):
        checkpoint.load(tmp_path / "last.pt")
