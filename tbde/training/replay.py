"""The trajectory replay buffer: compact storage of exploration transitions, sampled as slices.

A transition from the collector holds both observations (root and "next") of every robot:
local maps, action masks and the global map, ~0.5 MB at 222 x 222 with 2 robots. The buffer
stores them bit-packed (``PackMaps``: occupancy grids at 2 bits per cell, masks at 1 bit), drops
what the policy recomputes (logits, embeddings, LSTM outputs), and unpacks on sample, so a
10,000-transition buffer of the paper's setting fits in ~1.2 GB instead of ~5 GB.

``make_replay_buffer`` samples ``(B, T)`` slices of one trajectory each with a TorchRL
``SliceSampler`` (``output_layout="batch_time"``: short slices are padded and flagged False in
``("collector", "mask")``; the first step of every slice is marked ``is_init`` so recurrent
policies start from the stored state). Slices never cross a collector batch boundary
(``("collector", "segment_end")``), so data from several workers interleaves safely. By default
(`UniformSliceSampler`) every stored step is equally likely to be sampled; ``sampling="torchrl"``
keeps TorchRL's own draw (fewer padded steps, but short fragments and the ends of every fragment
are drawn far from uniformly).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, SliceSampler, TensorDictReplayBuffer
from torchrl.envs.transforms import Transform

from tbde.envs.keys import (
    ACTION_LOG_PROB,
    ACTION_MASK,
    CANDIDATE_ACTION_MASK,
    DIRECTION_ACTION_MASK,
    EMBEDDING,
    GLOBAL_MAP,
    LOCAL_MAP,
    LOGITS,
    MEMORY,
    PATCH_TOKENS,
    SEGMENT_END,
    TARGET_DISTANCE,
    TRAJ_IDS,
)
from tbde.objectives.config import SLICE_SAMPLINGS as SAMPLINGS

#: Occupancy grids (0 unknown / 100 obstacle / 200 free) stored at 2 bits per cell.
GRID_KEYS = [LOCAL_MAP, GLOBAL_MAP]
#: Boolean masks stored at 1 bit per cell.
MASK_KEYS = [ACTION_MASK]
#: Float maps (the planner's path lengths in cells, ``ExplorationEnv(distances=True)``) stored as
#: float16: 3 significant digits, exact for integers up to 2048, enough for an input feature.
HALF_KEYS = [TARGET_DISTANCE]
#: Recomputed by the policy from the observation and recurrent state: never stored (the heads'
#: own action masks are H*W bools per robot).
DROP_KEYS = [LOGITS, EMBEDDING, MEMORY, ACTION_LOG_PROB, CANDIDATE_ACTION_MASK, DIRECTION_ACTION_MASK,
             PATCH_TOKENS]


def pack_grid(grid: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W) with values in {0, 100, 200} -> uint8 (..., ceil(H*W/4)), 2 bits per cell."""
    code = torch.div(grid, 100, rounding_mode="floor").to(torch.uint8).flatten(-2)
    pad = (-code.shape[-1]) % 4
    if pad:
        code = torch.nn.functional.pad(code, (0, pad))
    code = code.reshape(*code.shape[:-1], -1, 4)
    return code[..., 0] | (code[..., 1] << 2) | (code[..., 2] << 4) | (code[..., 3] << 6)


def unpack_grid(packed: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
    shifts = torch.tensor([0, 2, 4, 6], dtype=torch.uint8, device=packed.device)
    code = (packed.unsqueeze(-1) >> shifts) & 3
    flat = code.flatten(-2)[..., : shape[0] * shape[1]]
    return (flat * 100).reshape(*packed.shape[:-1], *shape)


def pack_mask(mask: torch.Tensor) -> torch.Tensor:
    """bool (..., N) -> uint8 (..., ceil(N/8)), 1 bit per entry."""
    m = mask.to(torch.uint8)
    pad = (-m.shape[-1]) % 8
    if pad:
        m = torch.nn.functional.pad(m, (0, pad))
    m = m.reshape(*m.shape[:-1], -1, 8)
    weights = torch.tensor([1, 2, 4, 8, 16, 32, 64, 128], dtype=torch.uint8, device=m.device)
    return (m * weights).sum(-1, dtype=torch.uint8)


def unpack_mask(packed: torch.Tensor, n: int) -> torch.Tensor:
    shifts = torch.arange(8, dtype=torch.uint8, device=packed.device)
    return ((packed.unsqueeze(-1) >> shifts) & 1).flatten(-2)[..., :n].to(torch.bool)


class PackMaps(Transform):
    """Replay-buffer transform: packs maps and masks on ``extend`` (``inv``), unpacks on ``sample``.

    ``map_shape`` is (H, W). Works on the root and "next" entries; drops ``DROP_KEYS``.
    """

    def __init__(self, map_shape: tuple[int, int]):
        super().__init__(in_keys=[], out_keys=[])
        self.map_shape = tuple(int(x) for x in map_shape)

    def _prefixes(self, td: TensorDictBase):
        keys = td.keys(include_nested=True)
        return [p for p in ((), ("next",)) if p == () or "next" in keys]

    def _inv_call(self, td: TensorDictBase) -> TensorDictBase:
        td = td.exclude(*DROP_KEYS, *[("next", *k) for k in DROP_KEYS])
        for p in self._prefixes(td):
            for key in GRID_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, pack_grid(td.get(k)))
            for key in MASK_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, pack_mask(td.get(k)))
            for key in HALF_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, td.get(k).to(torch.float16))
        return td

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        h, w = self.map_shape
        for p in self._prefixes(td):
            for key in GRID_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, unpack_grid(td.get(k), (h, w)))
            for key in MASK_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, unpack_mask(td.get(k), h * w))
            for key in HALF_KEYS:
                k = (*p, *key)
                if k in td.keys(include_nested=True):
                    td.set(k, td.get(k).to(torch.float32))
        return td


def mark_segments(data: TensorDictBase) -> TensorDictBase:
    """Flatten a collector batch (…, T) to 1-D, marking the last step of each env's segment.

    The SliceSampler then never stitches one worker's segment to another's (or to the next batch).
    The collector's trajectory ids are dropped: they count from 0 in a resumed run's new collector.
    """
    end = torch.zeros(data.shape, dtype=torch.bool, device=data.device)
    end[..., -1] = True
    data = data.exclude(TRAJ_IDS)
    data.set(SEGMENT_END, end)
    return data.reshape(-1)


class UniformSliceSampler(SliceSampler):
    """A `SliceSampler` under which every stored step is equally likely to be sampled.

    TorchRL's draws a fragment (the steps between two end flags) uniformly, whatever its length,
    then a start inside it: short fragments (the pieces of an episode cut at collector batch
    ends) are oversampled, and the first and last steps of every fragment (an episode's start,
    its final reward) are rarely covered. Here slices may overhang either end of a fragment
    (``span=True``: they are cut there, the rest is padding), so each of a fragment's steps is
    covered by the same number of starts, and fragments are drawn in proportion to their number
    of starts per covered step, ``(L + s - 1) / s`` for length L and slice length s = min(L, T).
    """

    def __init__(self, **kwargs):
        super().__init__(span=True, **kwargs)

    def _sample_slices(self, lengths, start_idx, stop_idx, seq_length, num_slices, storage_length,
                       traj_idx=None, *, storage):
        if traj_idx is None:
            s = lengths.clamp_max(seq_length).to(torch.float64)
            weights = (lengths.to(torch.float64) + s - 1) / s
            traj_idx = torch.multinomial(weights, num_slices, replacement=True, generator=self._rng)
        return super()._sample_slices(lengths, start_idx, stop_idx, seq_length, num_slices, storage_length,
                                      traj_idx=traj_idx, storage=storage)


def make_replay_buffer(
    capacity: int,
    batch_size: int,
    slice_len: int,
    map_shape: tuple[int, int],
    device="cpu",
    seed: int | None = None,
    sampling: str = "uniform",
    generator: torch.Generator | None = None,
) -> TensorDictReplayBuffer:
    """``capacity`` transitions, batches of ``batch_size`` = slices of ``slice_len`` steps (B, T);
    ``sampling``: ``"uniform"`` (`UniformSliceSampler`) or ``"torchrl"`` (TorchRL's `SliceSampler`).
    The slices are drawn with ``generator``, else a new one seeded ``seed``, else torch's global one
    (``ReplayBuffer.set_rng`` gives the buffer another)."""
    if capacity < 1:
        raise ValueError(f"replay capacity must be >= 1, got {capacity}")
    if slice_len < 1 or batch_size < slice_len or batch_size % slice_len:
        raise ValueError(f"batch_size ({batch_size}) must be a positive multiple of slice_len ({slice_len})")
    if sampling not in SAMPLINGS:
        raise ValueError(f"algo.slice_sampling must be one of {SAMPLINGS}, got {sampling!r}")
    sampler = (UniformSliceSampler if sampling == "uniform" else SliceSampler)(
        slice_len=slice_len,
        end_keys=[("next", "done"), SEGMENT_END],
        strict_length=False,
        output_layout="batch_time",
    )
    gen = generator
    if gen is None and seed is not None:
        gen = torch.Generator()
        gen.manual_seed(seed)
    rb = TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity, device=device),
        sampler=sampler,
        batch_size=batch_size,
        transform=PackMaps(map_shape),
        generator=gen,
    )
    return rb
