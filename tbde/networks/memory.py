"""Per-robot LSTM memory over the agent group (torchrl ``LSTMModule``), and its env primer."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import LSTMModule

from tbde.envs.keys import ACTING, AGENTS, DECISION_AGE, EMBEDDING, IS_INIT, MEMORY, RECURRENT_C, RECURRENT_H


class AgentLSTM(TensorDictModuleBase):
    """Per-robot LSTM memory over the agent group that advances only on the robot's own decisions.

    Reads ("agents", in_key), ("agents", "observation", "decision_age") (the robot's own clock:
    seconds since it last chose a goal, an input beside the embedding), ("agents", "acting"),
    ("agents", "recurrent_state_h"/"_c") (n, 1, hidden) per step and the root "is_init"; writes
    ("agents", out_key) and ("next", "agents", "recurrent_state_h"/"_c"). A robot that is not
    acting keeps its state: its memory never sees a step it did not decide (a teammate's event).
    The cells are torchrl ``LSTMModule``s (their ``nn.LSTM`` stepped here one decision at a time,
    since the gate differs per robot and step); their primer gives the env's zero states. In
    recurrent mode (``set_recurrent_mode(True)``, batches (B, T)) the steps run in order. As in
    ``LSTMModule``, a single step at "is_init" starts from zeros, and a sequence starts (and
    restarts at an "is_init" step) from the stored state of that step.
    """

    _owns_tensordict_primers = True  # get_primers_from_module: use ours, not the inner module's
    active: tuple[int, ...] | None = None  # as AgentStack.active (tbde.networks.inference)

    def __init__(self, input_size: int, hidden_size: int, in_key=EMBEDDING, out_key=MEMORY,
                 n_agents: int | None = None, shared: bool = False):
        super().__init__()
        if not shared and (n_agents is None or n_agents < 1):
            raise ValueError(f"n_agents must be >= 1 for per-agent LSTMs, got {n_agents!r}")

        def make():
            return LSTMModule(
                input_size=input_size + 1,  # + the decision age
                hidden_size=hidden_size,
                in_keys=["x", "recurrent_state_h", "recurrent_state_c"],
                out_keys=["y", ("next", "recurrent_state_h"), ("next", "recurrent_state_c")],
            )

        self.lstms = nn.ModuleList([make() for _ in range(1 if shared else n_agents)])
        self.n_agents = n_agents
        self.hidden_size = hidden_size
        self.in_key, self.out_key = in_key, out_key
        self.in_keys = [in_key, DECISION_AGE, ACTING, RECURRENT_H, RECURRENT_C, IS_INIT]
        self.out_keys = [out_key, ("next", *RECURRENT_H), ("next", *RECURRENT_C)]

    @property
    def lstm(self) -> LSTMModule:
        """The first (or shared) LSTMModule: its recurrent mode and primer specs stand for all."""
        return self.lstms[0]

    def _cell(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        """One step of every robot's LSTM: x (..., n, F), h / c (..., n, 1, H) -> y, h', c'.
        With ``active`` set (inference only), the other robots' cells are skipped: y 0, h and c kept."""
        if self.active is None:
            return self._step(list(self.lstms), x, h, c)
        rows = torch.tensor(self.active, device=x.device)
        lstms = list(self.lstms) if len(self.lstms) == 1 else [self.lstms[i] for i in self.active]
        y, h1, c1 = self._step(lstms, x.index_select(-2, rows), h.index_select(-3, rows),
                               c.index_select(-3, rows))
        y = y.new_zeros(*x.shape[:-1], y.shape[-1]).index_copy(-2, rows, y)
        return y, h.index_copy(-3, rows, h1), c.index_copy(-3, rows, c1)

    def _step(self, lstms: list, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        """``_cell`` for the robots of ``x`` (..., k, F): one LSTM for all, or one per robot."""
        lead, n = x.shape[:-2], x.shape[-2]
        outs = []
        groups = [slice(None)] if len(lstms) == 1 else [slice(i, i + 1) for i in range(n)]
        for m, g in zip(lstms, groups, strict=True):
            xi, hi, ci = x[..., g, :], h[..., g, :, :], c[..., g, :, :]
            k = xi.shape[-2]
            if self.active is not None:  # inference: the cell by hand, cheaper for one step
                hidden = self.hidden_size
                y, (h1, c1) = _lstm_step(m.lstm, xi.reshape(-1, 1, xi.shape[-1]), hi.reshape(1, -1, hidden),
                                         ci.reshape(1, -1, hidden))
            else:
                y, (h1, c1) = m.lstm(xi.reshape(-1, 1, xi.shape[-1]),
                                     (hi.reshape(-1, 1, self.hidden_size).transpose(0, 1).contiguous(),
                                      ci.reshape(-1, 1, self.hidden_size).transpose(0, 1).contiguous()))
            shape = (*lead, k, 1, self.hidden_size)
            outs.append((y.reshape(*lead, k, self.hidden_size), h1.transpose(0, 1).reshape(shape),
                         c1.transpose(0, 1).reshape(shape)))
        return tuple(torch.cat([o[j] for o in outs], dim=-3 if j else -2) for j in range(3))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agents = tensordict.get(AGENTS)
        bs = agents.batch_size  # (..., n) step mode; (..., T, n) recurrent mode
        x = agents.get(self.in_key[-1])
        age = agents.get(DECISION_AGE[1:], None)  # absent (hand-made inputs): 0
        age = torch.zeros(*x.shape[:-1], 1, device=x.device) if age is None else age
        x = torch.cat([x, torch.log1p(age.to(x.dtype))], -1)
        acting = agents.get(ACTING[-1], None)  # absent: every robot decides
        acting = torch.ones(*bs, 1, dtype=torch.bool, device=x.device) if acting is None else acting.bool()
        is_init = tensordict.get(IS_INIT, None)
        if is_init is None:
            is_init = torch.zeros(*tensordict.batch_size, 1, dtype=torch.bool, device=x.device)
        zeros = torch.zeros(*bs, 1, self.hidden_size, device=x.device, dtype=x.dtype)
        h_in, c_in = agents.get(RECURRENT_H[-1], zeros), agents.get(RECURRENT_C[-1], zeros)
        recurrent = self.lstm.recurrent_mode
        if recurrent and len(bs) < 2:
            raise ValueError("recurrent mode needs a time dim before the agent dim")
        if not recurrent:  # one step: a time dim of 1
            x, acting, is_init, h_in, c_in = (v.unsqueeze(len(bs) - 1)
                                              for v in (x, acting, is_init, h_in, c_in))
        t_dim = x.dim() - 3  # x (..., T, n, F)
        ys, hs, cs = [], [], []
        h, c = h_in.select(t_dim, 0), c_in.select(t_dim, 0)
        for t in range(x.shape[t_dim]):
            # as LSTMModule: a step at "is_init" starts from zeros; a sequence from the stored state
            restart = is_init.select(t_dim, t).reshape(*h.shape[:-3], 1, 1, 1)
            h0 = h_in.select(t_dim, t) if recurrent else torch.zeros_like(h)
            c0 = c_in.select(t_dim, t) if recurrent else torch.zeros_like(c)
            h, c = torch.where(restart, h0, h), torch.where(restart, c0, c)
            y, h1, c1 = self._cell(x.select(t_dim, t), h, c)
            gate = acting.select(t_dim, t).unsqueeze(-1)  # (..., n, 1, 1): only a deciding robot moves on
            h, c = torch.where(gate, h1, h), torch.where(gate, c1, c)
            ys.append(y)
            hs.append(h)
            cs.append(c)
        y, h1, c1 = (torch.stack(v, t_dim) for v in (ys, hs, cs))
        if not recurrent:
            y, h1, c1 = (v.squeeze(t_dim) for v in (y, h1, c1))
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


def _lstm_step(lstm: nn.LSTM, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
    """``lstm(x, (h, c))`` for one step (x (B, 1, F), h / c (1, B, H)) of a one-layer LSTM, by its
    equations (PyTorch's gate order i, f, g, o)."""
    gates = (F.linear(x[:, 0], lstm.weight_ih_l0, lstm.bias_ih_l0)
             + F.linear(h[0], lstm.weight_hh_l0, lstm.bias_hh_l0))
    i, f, g, o = gates.chunk(4, -1)
    c1 = torch.sigmoid(f) * c[0] + torch.sigmoid(i) * torch.tanh(g)
    h1 = torch.sigmoid(o) * torch.tanh(c1)
    return h1.unsqueeze(1), (h1.unsqueeze(0), c1.unsqueeze(0))


def find_lstm(policy: nn.Module) -> AgentLSTM | None:
    """The policy's per-robot LSTM, or None for a feed-forward policy."""
    return next((m for m in policy.modules() if isinstance(m, AgentLSTM)), None)


def primer(policy: nn.Module, n_agents: int | None = None) -> TensorDictPrimer:
    """The env's TensorDictPrimer for ``policy``'s per-agent LSTM state (append with InitTracker)."""
    lstm = find_lstm(policy)
    if lstm is None:
        raise ValueError("policy has no LSTM")
    return lstm.make_tensordict_primer(n_agents)
