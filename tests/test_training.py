"""icon.training: checkpoints written atomically are the same bytes for the same payload."""

from __future__ import annotations

import torch

from icon.training import save_checkpoint


def test_checkpoint_bytes_do_not_depend_on_the_temporary_name(tmp_path):
    payload = {"state": {"w": torch.arange(6.0).reshape(2, 3)}, "meta": {"step": 3}}
    save_checkpoint(tmp_path / "a.pt", payload)
    save_checkpoint(tmp_path / "b" / "a.pt", payload)
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "b" / "a.pt").read_bytes()
    loaded = torch.load(tmp_path / "a.pt", weights_only=False)
    assert torch.equal(loaded["state"]["w"], payload["state"]["w"])
    assert loaded["meta"] == payload["meta"]
