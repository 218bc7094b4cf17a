"""Per-robot parameters: one copy of a network per agent (the paper's MADDPG), or one shared copy."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import torch
from torch import nn


class AgentStack(nn.Module):
    """Applies copy i of a module to agent i's slice of the input.

    ``make()`` builds one copy; there are ``n_agents`` copies, or one when ``shared``. The input
    is (..., n, *feature) with ``feature_dims`` trailing feature dims; the agent dim is the one
    just before them. Output: (..., n, *out_feature). A shared copy runs once on the whole batch.

    ``active`` (set only by ``tbde.networks.inference.fast_inference``, never in training): the
    agents whose outputs are used; only their rows run and the others' outputs are zeros.
    ``rows`` (set only by `only_rows`, for a loss that reads the deciding robots alone): bool over the
    input's leading dims, agent dim included; the copies run on those rows only, zeros elsewhere.
    """

    active: tuple[int, ...] | None = None
    rows: torch.Tensor | None = None

    def __init__(self, make: Callable[[], nn.Module], n_agents: int, shared: bool, feature_dims: int):
        super().__init__()
        if not shared and (n_agents is None or n_agents < 1):
            raise ValueError(f"n_agents must be >= 1 for per-agent parameters, got {n_agents!r}")
        self.shared = bool(shared)
        self.n_agents = n_agents
        self.feature_dims = feature_dims
        self.copies = nn.ModuleList([make() for _ in range(1 if shared else n_agents)])

    def __getitem__(self, i: int) -> nn.Module:
        return self.copies[0 if self.shared else i]

    def forward(self, x: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        """``extra`` inputs (any feature dims) share ``x``'s leading dims, agent dim included."""
        d = x.dim() - self.feature_dims - 1
        if self.active is not None:
            return self._active_only(d, x, *extra)
        if self.rows is not None:
            return self._rows_only(d, x, *extra)
        if self.shared:
            return self.copies[0](x, *extra)
        if d < 0 or x.shape[d] != self.n_agents:
            raise ValueError(
                f"expected an agent dim of size {self.n_agents} before {self.feature_dims} "
                f"feature dims, got shape {tuple(x.shape)}"
            )
        # unbind: one backward op (a stack) instead of n full-size zero-filled select gradients
        parts = zip(*(t.unbind(d) for t in (x, *extra)), strict=True)
        return torch.stack([m(*xi) for m, xi in zip(self.copies, parts, strict=True)], dim=d)

    def _rows_only(self, d: int, *inputs: torch.Tensor) -> torch.Tensor:
        """Each copy on its agent's rows of ``rows`` (over the leading dims), zeros for the others."""
        lead = inputs[0].shape[:d + 1]
        if tuple(self.rows.shape) != tuple(lead):
            raise ValueError(f"only_rows: rows of shape {tuple(self.rows.shape)} for inputs whose leading "
                             f"dims are {tuple(lead)}")
        if self.shared:
            return on_rows(self.copies[0], inputs, self.rows)
        if lead[d] != self.n_agents:
            raise ValueError(f"expected an agent dim of size {self.n_agents}, got {tuple(inputs[0].shape)}")
        return torch.stack([on_rows(m, [t.select(d, i) for t in inputs], self.rows.select(d, i))
                            for i, m in enumerate(self.copies)], dim=d)

    def _active_only(self, d: int, *inputs: torch.Tensor) -> torch.Tensor:
        """The outputs of the ``active`` agents' rows, zeros for the others."""
        n = inputs[0].shape[d]
        if self.shared:
            rows = torch.tensor(self.active, device=inputs[0].device)
            y = self.copies[0](*(t.index_select(d, rows) for t in inputs))
            return y.new_zeros(*y.shape[:d], n, *y.shape[d + 1:]).index_copy(d, rows, y)
        if n != self.n_agents:
            raise ValueError(f"expected an agent dim of size {self.n_agents}, got {tuple(inputs[0].shape)}")
        parts = list(zip(*(t.unbind(d) for t in inputs), strict=True))
        ys = {i: self.copies[i](*parts[i]) for i in self.active}
        zero = torch.zeros_like(next(iter(ys.values())))
        return torch.stack([ys.get(i, zero) for i in range(n)], dim=d)


def on_rows(fn: Callable, inputs, rows: torch.Tensor, with_index: bool = False):
    """``fn`` on the rows where ``rows`` (bool over the inputs' leading dims) is true, zeros elsewhere; its
    output (a tensor or a tuple of tensors) scattered back to every row. ``with_index``: ``fn`` also gets
    the picked rows' flat indices (R,) as its last argument. None inputs pass through as None."""
    idx = rows.reshape(-1).nonzero().squeeze(-1)
    some = idx.numel() > 0  # none: one row runs for the output's shape, and every output is zero
    pick = idx if some else idx.new_zeros(1)
    n = rows.dim()
    picked = [None if t is None else t.reshape(-1, *t.shape[n:]).index_select(0, pick) for t in inputs]
    out = fn(*picked, pick) if with_index else fn(*picked)

    def back(y):
        full = y.new_zeros(rows.numel(), *y.shape[1:])
        return (full.index_copy(0, idx, y) if some else full).reshape(*rows.shape, *y.shape[1:])

    return tuple(back(y) for y in out) if isinstance(out, tuple) else back(out)


@contextlib.contextmanager
def only_rows(module: nn.Module, rows: torch.Tensor | None) -> Iterator[nn.Module]:
    """Within the block, every `AgentStack` of ``module`` runs on the rows where ``rows`` (bool over its
    inputs' leading dims, agent dim included) is true, zeros elsewhere: for a loss that reads only the
    deciding robots' outputs (with decisions in turn, one robot of n), exact for those rows, n times less
    work. None: every row, as outside the block."""
    stacks = [] if rows is None else [m for m in module.modules() if isinstance(m, AgentStack)]
    for m in stacks:
        m.rows = rows
    try:
        yield module
    finally:
        for m in stacks:
            m.__dict__.pop("rows", None)  # back to the class default
