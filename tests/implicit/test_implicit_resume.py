"""A killed and resumed implicit training ends with the weights of an uninterrupted one."""

from __future__ import annotations

import pytest
import torch

from icon.implicit.train import TrainSettings, train_implicit
from icon.training import CHECKPOINT_NAME, state_dict_digest


@pytest.fixture(scope="module")
def shards(body, tmp_path_factory):
    from icon.synth.generate import SynthSettings, generate_shard

    where = tmp_path_factory.mktemp("implicit_resume")
    tiny = SynthSettings(size=64, views=2, resolution=64, occ_near=300, occ_uniform=100)
    return [generate_shard(where / f"{split}.zip", split=split, shard=0, subjects_per_shard=1,
                           seed=2, settings=tiny, body=body) for split in ("train", "val")]


def _weights(path):
    return torch.load(path, weights_only=False)["model"]


def test_resumed_training_equals_uninterrupted(shards, tmp_path):
    train, val = shards
    s = TrainSettings(steps=12, batch_size=256, val_every=6, checkpoint_every=4,
                      domain_samples=64)
    full = train_implicit([train], [val], tmp_path / "full", s, train_dir=tmp_path / "full_t")
    # "killed" after 5 steps: the checkpoint of step 4 survives, step 5 is lost
    cut, state = tmp_path / "cut", tmp_path / "cut_t"
    assert train_implicit([train], [val], cut, s, train_dir=state, stop_after=5) is None
    assert torch.load(state / CHECKPOINT_NAME, weights_only=False)["step"] == 4
    assert not (cut / "implicit.pt").exists()  # only the final function is an output
    resumed = train_implicit([train], [val], cut, s, train_dir=state)
    a, b = _weights(full), _weights(resumed)
    for name in a:
        assert torch.equal(a[name], b[name]), name
    assert state_dict_digest(a) == state_dict_digest(b)
    full_ckpt, cut_ckpt = (torch.load(p, weights_only=False) for p in (full, resumed))
    assert [h["val_mse"] for h in full_ckpt["history"]] == \
        [h["val_mse"] for h in cut_ckpt["history"]]


def test_a_checkpoint_of_other_data_restarts_or_is_refused(shards, tmp_path):
    train, val = shards
    s = TrainSettings(steps=4, batch_size=128, val_every=2, domain_samples=0)
    train_implicit([train], [val], tmp_path / "a", s, train_dir=tmp_path / "t")
    other = TrainSettings(**{**s.as_dict(), "domain_samples": 16})  # other settings
    with pytest.raises(ValueError, match="other settings"):
        train_implicit([train], [val], tmp_path / "a", other, train_dir=tmp_path / "t")
    # same settings, other data (train and val swapped): refused, or afresh when asked
    with pytest.raises(ValueError, match="other data"):
        train_implicit([val], [train], tmp_path / "a", s, train_dir=tmp_path / "t")
    fresh = train_implicit([val], [train], tmp_path / "b", s, train_dir=tmp_path / "t",
                           restart_on_mismatch=True)
    alone = train_implicit([val], [train], tmp_path / "c", s, train_dir=tmp_path / "u")
    assert state_dict_digest(_weights(fresh)) == state_dict_digest(_weights(alone))
