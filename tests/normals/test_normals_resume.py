"""A killed and resumed training of the normal networks ends with the weights of an
uninterrupted one."""

from __future__ import annotations

import torch

from icon.normals.train import TrainSettings, train_normals
from icon.training import CHECKPOINT_NAME, state_dict_digest


def test_resumed_training_equals_uninterrupted(body, tmp_path):
    from icon.synth.generate import SynthSettings, generate_shard

    tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=100, occ_uniform=100)
    train, val = (generate_shard(tmp_path / f"{split}.zip", split=split, shard=0,
                                 subjects_per_shard=1, seed=2, settings=tiny, body=body)
                  for split in ("train", "val"))
    s = TrainSettings(steps=6, batch_size=2, crop=32, val_every=4, checkpoint_every=2,
                      val_samples=1, l1_control_steps=3, precision="fp32")
    full = tmp_path / "full"
    train_normals([train], [val], full, s, train_dir=tmp_path / "full_t")
    # "killed" after 3 steps: the checkpoint of step 2 survives, step 3 is lost
    cut, state = tmp_path / "cut", tmp_path / "cut_t"
    assert train_normals([train], [val], cut, s, train_dir=state, stop_after=3) is None
    assert torch.load(state / CHECKPOINT_NAME, weights_only=False)["step"] == 2
    assert not (cut / "normals.pt").exists() and not (cut / CHECKPOINT_NAME).exists()
    last = train_normals([train], [val], cut, s, train_dir=state)
    assert last["step"] == 6
    for name in ("normals.pt", "normals_noprior.pt", "normals_l1.pt"):
        a, b = (torch.load(d / name, weights_only=False)["model"] for d in (full, cut))
        for key in a:
            assert torch.equal(a[key], b[key]), (name, key)
        assert state_dict_digest(a) == state_dict_digest(b)
    for name in ("val_grid.png", "loss.png", "history.json"):
        assert (cut / name).is_file(), name
    # the train losses between validations survive the cut too
    history = [torch.load(d / "normals.pt", weights_only=False)["final_validation"]
               for d in (full, cut)]
    assert {k: v for k, v in history[0].items() if k != "seconds"} == \
        {k: v for k, v in history[1].items() if k != "seconds"}
