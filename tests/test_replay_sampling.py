"""The replay's slice sampler draws every stored step equally often (TorchRL's own does not)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tbde.envs.keys import VALID
from tbde.training.replay import make_replay_buffer, mark_segments

SLICE, BATCH = 8, 64
#: fragment lengths between end flags: whole episodes and the pieces that collector batches cut off
LENGTHS = [1, 2, 3, 5, 8, 13, 21, 40, 3, 30, 1, 17, 9, 60, 4, 25]


def _buffer(sampling: str, batch: int = BATCH):
    ends = np.zeros(sum(LENGTHS), dtype=bool)
    ends[np.cumsum(LENGTHS) - 1] = True
    n = len(ends)
    data = TensorDict({"next": {"done": torch.tensor(ends).unsqueeze(-1),
                                "truncated": torch.zeros(n, 1, dtype=torch.bool)},
                       "step": torch.arange(n), "is_init": torch.zeros(n, 1, dtype=torch.bool)},
                      batch_size=[n])
    rb = make_replay_buffer(n, batch, SLICE, (4, 4), seed=0, sampling=sampling)
    rb.extend(mark_segments(data.unsqueeze(0)))
    return rb, n


def _rates(sampling: str, slices: int):
    rb, n = _buffer(sampling, batch=64 * SLICE)  # 64 slices per draw: the draw's own cost amortised
    batches = slices // 64
    hits = torch.zeros(n)
    for _ in range(batches):
        s = rb.sample()
        valid = s[VALID].reshape(-1)
        hits.index_add_(0, s["step"].reshape(-1)[valid], torch.ones(int(valid.sum())))
    return (hits / hits.mean()).numpy()


def _per_fragment(rate):
    bounds = np.concatenate([[0], np.cumsum(LENGTHS)])
    return {k: rate[a:b] for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))}


def test_every_stored_step_is_sampled_alike():
    rate = _rates("uniform", 12000)  # slices: ~240 hits per step, +-6.5 % noise
    frags = _per_fragment(rate)
    means = np.array([r.mean() for r in frags.values()])
    assert np.all(np.abs(means - 1) < 0.2), dict(zip(LENGTHS, means.round(2), strict=True))
    long_ends = np.array([[r[0], r[-1]] for r in frags.values() if len(r) >= 17])
    assert np.all(np.abs(long_ends.mean(0) - 1) < 0.2), "an episode's first and last steps as often"


def test_torchrl_sampler_is_what_the_uniform_one_fixes():
    frags = _per_fragment(_rates("torchrl", 2400))
    short = np.mean([r.mean() for r in frags.values() if len(r) <= 3])
    long = np.mean([r.mean() for r in frags.values() if len(r) >= 30])
    assert short > 2.5 * long  # fragments drawn uniformly: a 1-step one as often as a 60-step one
    assert np.mean([r[0] for r in frags.values() if len(r) >= 17]) < 0.4


def test_slices_stay_inside_one_fragment():
    rb, _ = _buffer("uniform")
    fragment_of = np.repeat(np.arange(len(LENGTHS)), LENGTHS)
    for _ in range(20):
        s = rb.sample()
        assert s.shape == (BATCH // SLICE, SLICE) and s["is_init"][:, 0].all()
        for row, ok in zip(s["step"], s[VALID], strict=True):
            real = row[ok].numpy()
            assert len(real) and ok[: len(real)].all(), "padding only after the real steps"
            assert len(set(fragment_of[real])) == 1 and np.all(np.diff(real) == 1)


@pytest.mark.parametrize("sampling", ["bad"])
def test_unknown_sampling_is_named(sampling):
    with pytest.raises(ValueError, match="algo.slice_sampling"):
        make_replay_buffer(16, 8, 4, (4, 4), sampling=sampling)
