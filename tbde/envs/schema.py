"""The observation schema: every entry the envs emit, described once.

Each `Entry` gives its TensorDict key (from `tbde.envs.keys`; its last element is the entry's name in
the flat numpy dicts of `observe`, Gymnasium and PettingZoo), its dtype, its shape and its bounds as
functions of the env's `Sizes` (n robots, map H x W, k candidates, s sectors), who may read it, and the
group that switches it on:

- ``reader="actor"``: what that robot knows (its own map, what it last heard, its targets): a policy
  input. ``reader="critic"``: the server's view and the true metrics (they use the ground truth or
  every robot's map): centralised critics, losses and logs only, never a policy.
- ``group``: "base" (always), "distances" / "candidates" / "sectors" (on request: `EnvOptions`, which a
  model declares through `tbde.networks.factory.env_options`), "metrics" and "step" (written by the
  TorchRL env's steps; the Gymnasium and PettingZoo envs report them in ``info``).

Bounds are true bounds: every value the envs emit lies in them (``tests/test_observation_schema.py``
runs episodes and checks). ``None`` bounds: unbounded (the running metrics, NaN overlap included).
The TorchRL specs (`tbde.envs.torchrl_env`), the Gymnasium ``Dict`` (`tbde.envs.gym_env`) and the
PettingZoo spaces (`tbde.envs.pettingzoo_env`) are all generated from `SCHEMA`; no numpy, torch or
gymnasium object lives here beyond numpy dtypes and bounds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tbde.envs import keys as K
from tbde.world.candidate_tokens import CAP, FEATURES, N_FEATURES
from tbde.world.cells import FREE

#: Seconds reported for a teammate never heard from (the world says inf; specs stay finite).
AGE_CAP_S = 1.0e4
READERS = ("actor", "critic")
#: The groups `observe` builds (the envs' observations); "metrics" and "step" come with the TorchRL steps.
OBSERVED_GROUPS = ("base", "distances", "candidates", "sectors")
GROUPS = OBSERVED_GROUPS + ("metrics", "step")


@dataclass(frozen=True)
class Sizes:
    """The sizes an env's entries depend on: ``n`` robots, map ``h`` x ``w``, ``candidates`` tokens
    and ``sectors`` direction sectors per robot (0: that group is off)."""

    n: int
    h: int
    w: int
    candidates: int = 0
    sectors: int = 0


Bound = float | int | bool | Callable[[Sizes], "float | np.ndarray"] | None


@dataclass(frozen=True)
class Entry:
    """One observation entry. ``shape(sizes)``: the whole team's array (agent entries lead with n);
    ``low`` / ``high``: a number or ``sizes -> array`` broadcast against the trailing dimensions
    (so robot i's rows have the same bounds), None for unbounded."""

    key: tuple[str, ...]
    dtype: type
    shape: Callable[[Sizes], tuple[int, ...]]
    low: Bound
    high: Bound
    reader: str
    group: str
    doc: str = field(default="", compare=False)

    def __post_init__(self):
        if self.reader not in READERS:
            raise ValueError(f"Entry {self.key}: reader must be one of {READERS}, got {self.reader!r}")
        if self.group not in GROUPS:
            raise ValueError(f"Entry {self.key}: group must be one of {GROUPS}, got {self.group!r}")
        if (self.low is None) != (self.high is None):
            raise ValueError(f"Entry {self.key}: give both bounds or neither")

    @property
    def name(self) -> str:
        """Its name in the flat dicts (`observe`, Gymnasium, PettingZoo): the key's last element."""
        return self.key[-1]

    @property
    def per_agent(self) -> bool:
        """Whether its first dimension is the robot (under "agents", batch n in TorchRL)."""
        return self.key[0] == K.AGENTS

    @property
    def bounded(self) -> bool:
        return self.low is not None

    def bounds(self, sizes: Sizes, shape: tuple[int, ...] | None = None):
        """(low, high) for ``shape`` (default the team's): numbers where uniform, else arrays of it."""
        shape = self.shape(sizes) if shape is None else shape
        lo, hi = (b(sizes) if callable(b) else b for b in (self.low, self.high))
        if np.ndim(lo) == 0 and np.ndim(hi) == 0:
            return lo, hi
        return tuple(np.broadcast_to(np.asarray(b, dtype=self.dtype), shape).copy() for b in (lo, hi))


@dataclass(frozen=True)
class EnvOptions:
    """What an env emits beyond the base entries, and how its robots decide: the one declaration a
    model makes (`tbde.networks.factory.env_options`) and every env built for it takes.

    ``distances``: the planner's path lengths; ``candidates=k``: each acting robot's k nearest frontier
    targets as tokens (`tbde.world.candidate_tokens`); ``sectors=s``: each direction sector's nearest target
    (DME-DRL, `tbde.world.sectors`); ``turns``: decisions in turn (TorchRL env and learned methods).
    """

    distances: bool = False
    candidates: int = 0
    sectors: int = 0
    turns: bool = False

    def __post_init__(self):
        c, s = self.candidates, self.sectors
        if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c <= 1024:
            raise ValueError(f"candidates must be an integer in 0..1024 (0: none), got {c!r}")
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 64:
            raise ValueError(f"sectors must be an integer in 0..64 (0: none), got {s!r}")
        object.__setattr__(self, "distances", bool(self.distances))
        object.__setattr__(self, "turns", bool(self.turns))

    @property
    def groups(self) -> tuple[str, ...]:
        """The observed groups these options switch on, "base" first."""
        on = {"distances": self.distances, "candidates": self.candidates, "sectors": self.sectors}
        return ("base",) + tuple(g for g in OBSERVED_GROUPS[1:] if on[g])

    def sizes(self, n: int, h: int, w: int) -> Sizes:
        return Sizes(n, h, w, self.candidates, self.sectors)


# --------------------------------------------------------------------------------- bounds
def _rc(s: Sizes) -> np.ndarray:
    """The largest (row, col)."""
    return np.array([s.h - 1, s.w - 1], dtype=np.int64)


def _flat(s: Sizes) -> int:
    """The largest flat cell index."""
    return s.h * s.w - 1


def _path(s: Sizes) -> float:
    """A shortest path visits each cell at most once, each step <= sqrt(2) cells: < 2 H W."""
    return 2.0 * s.h * s.w


#: Candidate features: offsets are clipped to +-CAP, the rest lie in [0, CAP] (fractions and flags in [0, 1],
#: the cluster term log1p(cells) / 5 < CAP on any map under e^50 cells, the gain a share of the LiDAR disk).
_FEATURE_LOW = np.array([-CAP if f in ("dx_m", "dy_m") else 0.0 for f in FEATURES], dtype=np.float32)


def _e(key, dtype, shape, low, high, reader="actor", group="base", doc=""):
    return Entry(key, dtype, shape, low, high, reader, group, doc)


_BASE_AGENT = (
    _e(K.LOCAL_MAP, np.uint8, lambda s: (s.n, s.h, s.w), 0, FREE,
       doc="each robot's map: unknown 0, obstacle 100, free 200"),
    _e(K.CELL, np.int64, lambda s: (s.n, 2), 0, _rc, doc="the robot's own (row, col)"),
    _e(K.TEAMMATE_CELL, np.int64, lambda s: (s.n, s.n, 2), -1, _rc,
       doc="what robot i last heard of robot j's cell (itself: now); -1: never heard"),
    _e(K.TEAMMATE_GOAL, np.int64, lambda s: (s.n, s.n, 2), -1, _rc,
       doc="what robot i last heard of robot j's goal; -1: never heard or no goal"),
    _e(K.TEAMMATE_AGE, np.float32, lambda s: (s.n, s.n), 0.0, AGE_CAP_S,
       doc="seconds since i heard j; AGE_CAP_S where never"),
    _e(K.DECISION_AGE, np.float32, lambda s: (s.n, 1), 0.0, AGE_CAP_S,
       doc="seconds since the robot last chose a goal (its own clock)"),
)
_OPTIONAL_AGENT = (
    _e(K.TARGET_DISTANCE, np.float32, lambda s: (s.n, s.h * s.w), 0.0, _path, group="distances",
       doc="path length (cells) from each acting robot to each of its targets; 0 elsewhere"),
    _e(K.CANDIDATE_FEATURES, np.float32, lambda s: (s.n, s.candidates, N_FEATURES), lambda s: _FEATURE_LOW,
       CAP, group="candidates", doc="each acting robot's k nearest targets as tokens (candidate_tokens)"),
    _e(K.CANDIDATE_CELLS, np.int64, lambda s: (s.n, s.candidates), -1, _flat, group="candidates",
       doc="the tokens' flat cells; -1: padding"),
    _e(K.CANDIDATE_MASK, np.bool_, lambda s: (s.n, s.candidates), 0, 1, group="candidates",
       doc="real tokens (all False for a robot that is not acting)"),
    _e(K.SECTOR_CELLS, np.int64, lambda s: (s.n, s.sectors), -1, _flat, group="sectors",
       doc="each direction sector's nearest target (DME-DRL); -1: none"),
    _e(K.SECTOR_MASK, np.bool_, lambda s: (s.n, s.sectors), 0, 1, group="sectors",
       doc="sectors holding a target"),
)
_ACTION = (
    _e(K.ACTION_MASK, np.bool_, lambda s: (s.n, s.h * s.w), 0, 1,
       doc="an acting robot's frontier targets; else a single True at its own cell (a placeholder)"),
    _e(K.ACTING, np.bool_, lambda s: (s.n, 1), 0, 1, doc="the robot must choose a goal now"),
)
_STATE = (
    _e(K.GLOBAL_MAP, np.uint8, lambda s: (s.h, s.w), 0, FREE, "critic", doc="the server's merged map"),
    _e(K.STATE_CELLS, np.int64, lambda s: (s.n, 2), 0, _rc, "critic", doc="every robot's true cell"),
    _e(K.STATE_GOALS, np.int64, lambda s: (s.n, 2), -1, _rc, "critic",
       doc="every robot's goal (with this round's claims); -1: none"),
    _e(K.GOAL_DISTANCE, np.float32, lambda s: (s.n, 1), 0.0, _path, "critic", "distances",
       doc="the path (cells) each robot still has to travel to its goal; 0: none"),
)
_SCALAR = (1,)
_STEP = (
    *(_e(key, np.float32, lambda s: _SCALAR, None, None, "critic", "metrics", doc="running episode metric")
      for key in K.METRIC_FLOAT_KEYS),
    *(_e(key, np.int64, lambda s: _SCALAR, None, None, "critic", "metrics", doc="running episode metric")
      for key in K.METRIC_INT_KEYS),
    *(_e(key, np.float32, lambda s: _SCALAR, None, None, "critic", "step", doc="the step's reward term")
      for key in K.REWARD_TERM_KEYS),
    _e((K.ELAPSED_S,), np.float32, lambda s: _SCALAR, None, None, "critic", "step",
       doc="simulated seconds of the step"),
)

#: Every entry, in the order the envs lay them out.
SCHEMA: tuple[Entry, ...] = _BASE_AGENT + _OPTIONAL_AGENT + _ACTION + _STATE + _STEP
BY_NAME: dict[str, Entry] = {e.name: e for e in SCHEMA}
BY_KEY: dict[tuple[str, ...], Entry] = {e.key: e for e in SCHEMA}
assert len(BY_NAME) == len(SCHEMA), "entry names must be unique (they name the flat arrays)"


def entries(groups=OBSERVED_GROUPS, readers=READERS, per_agent: bool | None = None) -> tuple[Entry, ...]:
    """The entries of ``groups`` read by ``readers`` (``per_agent``: only robots' / only the team's)."""
    return tuple(e for e in SCHEMA if e.group in groups and e.reader in readers
                 and (per_agent is None or e.per_agent == per_agent))


def key_of(key) -> tuple[str, ...]:
    """A TensorDict key as a tuple (a root key may be a plain string)."""
    return key if isinstance(key, tuple) else (key,)
