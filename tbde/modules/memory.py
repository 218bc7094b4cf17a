"""Per-robot LSTM memory over the agent group (torchrl ``LSTMModule``), and its env primer."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import LSTMModule

from tbde.envs.keys import AGENTS, EMBEDDING, IS_INIT, MEMORY, RECURRENT_C, RECURRENT_H


def _select(td: TensorDictBase, dim: int, i: int) -> TensorDictBase:
    return td[(slice(None),) * dim + (i,)]


class AgentLSTM(TensorDictModuleBase):
    """torchrl ``LSTMModule`` over the agent group, one recurrent state per agent.

    Reads ("agents", in_key), ("agents", "recurrent_state_h"/"_c") (n, 1, hidden) per step and
    the root "is_init" (expanded to the agents); writes ("agents", out_key) and
    ("next", "agents", "recurrent_state_h"/"_c"). In recurrent mode the agents' time dim (the
    root's last batch dim) is moved last for the ``LSTMModule`` and back afterwards.
    """

    _owns_tensordict_primers = True  # get_primers_from_module: use ours, not the inner module's

    def __init__(self, input_size: int, hidden_size: int, in_key=EMBEDDING, out_key=MEMORY,
                 n_agents: int | None = None, shared: bool = False):
        super().__init__()
        if not shared and (n_agents is None or n_agents < 1):
            raise ValueError(f"n_agents must be >= 1 for per-agent LSTMs, got {n_agents!r}")

        def make():
            return LSTMModule(
                input_size=input_size,
                hidden_size=hidden_size,
                in_keys=["x", "recurrent_state_h", "recurrent_state_c"],
                out_keys=["y", ("next", "recurrent_state_h"), ("next", "recurrent_state_c")],
            )

        self.lstms = nn.ModuleList([make() for _ in range(1 if shared else n_agents)])
        self.n_agents = n_agents
        self.in_key, self.out_key = in_key, out_key
        self.in_keys = [in_key, RECURRENT_H, RECURRENT_C, IS_INIT]
        self.out_keys = [out_key, ("next", *RECURRENT_H), ("next", *RECURRENT_C)]

    @property
    def lstm(self) -> LSTMModule:
        """The first (or shared) LSTMModule: its recurrent mode and primer specs stand for all."""
        return self.lstms[0]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agents = tensordict.get(AGENTS)
        x = agents.get(self.in_key[-1])
        bs = agents.batch_size
        is_init = tensordict.get(IS_INIT, None)
        if is_init is None:
            is_init = torch.zeros(*tensordict.batch_size, 1, dtype=torch.bool, device=x.device)
        is_init = is_init.unsqueeze(-2).expand(*bs, 1)
        sub = {"x": x, "is_init": is_init}
        h, c = agents.get(RECURRENT_H[-1], None), agents.get(RECURRENT_C[-1], None)
        if h is not None:
            sub["recurrent_state_h"], sub["recurrent_state_c"] = h, c
        recurrent = self.lstm.recurrent_mode
        if recurrent:
            if len(bs) < 2:
                raise ValueError("recurrent mode needs a time dim before the agent dim")
            sub = {k: v.transpose(len(bs) - 1, len(bs) - 2) for k, v in sub.items()}
            sbs = (*bs[:-2], bs[-1], bs[-2])
        else:
            sbs = bs
        sub = TensorDict(sub, batch_size=sbs, device=None)
        if len(self.lstms) == 1:
            out = self.lstm(sub)
        else:  # agent i's LSTM on agent i's slice; the agent dim is sbs[-2] in recurrent mode
            d = len(sbs) - (2 if recurrent else 1)
            out = torch.stack([m(_select(sub, d, i))
                               for i, m in enumerate(self.lstms)], dim=d)
        y = out.get("y")
        h1, c1 = out.get(("next", "recurrent_state_h")), out.get(("next", "recurrent_state_c"))
        if recurrent:
            y, h1, c1 = (v.transpose(len(bs) - 1, len(bs) - 2) for v in (y, h1, c1))
        agents.set(self.out_key[-1], y)
        if "next" not in tensordict.keys():
            tensordict.set("next", TensorDict({}, batch_size=tensordict.batch_size))
        nxt = tensordict.get("next")
        if AGENTS not in nxt.keys():
            nxt.set(AGENTS, TensorDict({}, batch_size=bs))
        nxt.get(AGENTS).update({RECURRENT_H[-1]: h1, RECURRENT_C[-1]: c1})
        return tensordict

    def make_tensordict_primer(self, n_agents: int | None = None) -> TensorDictPrimer:
        """Primer for ("agents", "recurrent_state_h"/"_c"), zeros of shape (n, 1, hidden).

        Built from ``LSTMModule.make_tensordict_primer()`` (its (num_layers, hidden) specs),
        with the agent dim prepended and the keys moved under "agents".
        """
        n = n_agents or self.n_agents
        if n is None:
            raise ValueError("n_agents is needed to build the recurrent-state primer")
        base = self.lstm.make_tensordict_primer()
        specs = {}
        for key, spec in base.primers.items(include_nested=True, leaves_only=True):
            key = key if isinstance(key, tuple) else (key,)
            specs[key[-1]] = Unbounded(shape=(n, *spec.shape), dtype=spec.dtype)
        # The agents group keeps its (n,) shape: a shapeless nested spec would flatten the env's
        # "agents" Composite to shape () when the primer merges into the observation spec.
        return TensorDictPrimer(Composite({AGENTS: Composite(specs, shape=(n,))}), expand_specs=True)


def find_lstm(policy: nn.Module) -> AgentLSTM | None:
    """The policy's per-robot LSTM, or None for a feed-forward policy."""
    return next((m for m in policy.modules() if isinstance(m, AgentLSTM)), None)


def primer(policy: nn.Module, n_agents: int | None = None) -> TensorDictPrimer:
    """The env's TensorDictPrimer for ``policy``'s per-agent LSTM state (append with InitTracker)."""
    lstm = find_lstm(policy)
    if lstm is None:
        raise ValueError("policy has no LSTM")
    return lstm.make_tensordict_primer(n_agents)
