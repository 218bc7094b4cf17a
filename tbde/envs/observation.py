"""The one observation builder: what each robot knows, and the server's view for the critics.

`observe(world)` reads an `ExplorationWorld` into fresh numpy arrays (Gymnasium, PettingZoo);
`observation_tensordict(arrays)` arranges them under the keys of `tbde.envs.keys` (the TorchRL env
and the learned method `tbde_net`), so the policy sees the same input in training and evaluation.
"""

from __future__ import annotations

import numpy as np

from tbde.envs import keys as K
from tbde.envs.schema import AGE_CAP_S, OBSERVED_GROUPS, entries
from tbde.world.candidate_tokens import N_FEATURES, CandidateBuilder
from tbde.world.queries import HEARD_AGE, HEARD_CELL, HEARD_GOAL, DecisionQueries
from tbde.world.sectors import sector_targets

__all__ = ["AGE_CAP_S", "observation_tensordict", "observe"]


def observe(world: DecisionQueries, distances: bool = False, candidates: int = 0,
            builder: CandidateBuilder | None = None, fresh: dict[int, int] | None = None,
            token_robots=None, acting_robots=None, sectors: int = 0) -> dict[str, np.ndarray]:
    """The env's observation arrays of `world` (an `ExplorationWorld` or any `DecisionQueries`), named
    as the entries of `tbde.envs.schema` (their meanings: `tbde.envs.torchrl_env`); fresh copies.

    Shared by the envs and by learned methods that drive an `ExplorationWorld` directly.
    ``distances`` adds the planner's path lengths (cells): "target_distance" float32 (n, H*W), from
    each acting robot to each of its targets (0 elsewhere and for non-acting robots), and
    "goal_distance" float32 (n, 1), what each robot still has to travel to its goal (0: none).
    ``candidates=k`` adds each acting robot's k nearest targets as tokens (`tbde.world.candidate_tokens`):
    "candidate_features" float32 (n, k, F), "candidate_cells" int64 (n, k) (-1: padding) and
    "candidate_mask" bool (n, k) (all False for a robot that is not acting). ``fresh``: goals
    (cells) that robots chose earlier in this decision round; a robot's tokens count those of the
    teammates it is in contact with (decisions in turn, as the coordinated baselines make them).
    ``token_robots``: the acting robots that get tokens (default all; a turn needs only its own).
    ``acting_robots``: the robots marked acting (default ``world.asking``; a turn: the one deciding).
    A teammate in contact that chose in ``fresh`` shows that goal in "teammate_goal" (it said so).
    ``sectors=s`` adds each acting robot's nearest target per direction sector (DME-DRL;
    `tbde.world.sectors`): "sector_cells" int64 (n, s) (-1: none) and "sector_mask" bool (n, s).
    """
    n, h, w = world.n, world.h, world.w
    cells = world.cells()
    local = np.stack([world.local_map(i) for i in range(n)])
    mates = [world.teammates(i) for i in range(n)]
    mate_cell = np.stack([m[HEARD_CELL] for m in mates]).astype(np.int64)
    mate_goal = np.stack([m[HEARD_GOAL] for m in mates]).astype(np.int64)
    mate_age = np.minimum(np.stack([m[HEARD_AGE] for m in mates]), AGE_CAP_S).astype(np.float32)
    asking = world.asking if acting_robots is None else [i for i in acting_robots if i in world.asking]
    for j, goal in (fresh or {}).items():  # what teammates in contact just claimed, they told
        heard_now = mate_age[:, j] == 0.0
        heard_now[j] = True
        mate_goal[heard_now, j] = divmod(int(goal), w)
    acting = np.zeros((n, 1), dtype=bool)
    mask = np.zeros((n, h * w), dtype=bool)
    dist = np.zeros((n, h * w), dtype=np.float32) if distances else None
    for i in range(n):
        if i in asking:
            acting[i, 0] = True
            targets = world.targets(i)
            mask[i, targets.cells] = True
            if distances:
                dist[i, targets.cells] = targets.distances
        else:  # placeholder: a masked distribution never sees an all-False row
            mask[i, cells[i, 0] * w + cells[i, 1]] = True
    out = {
        K.LOCAL_MAP: local, K.CELL: cells.astype(np.int64), K.TEAMMATE_CELL: mate_cell,
        K.TEAMMATE_GOAL: mate_goal, K.TEAMMATE_AGE: mate_age,
        K.DECISION_AGE: np.minimum(world.decision_age_s(), AGE_CAP_S).astype(np.float32).reshape(n, 1),
        K.ACTION_MASK: mask, K.ACTING: acting,
        K.GLOBAL_MAP: np.array(world.global_map, dtype=np.uint8), K.STATE_CELLS: cells.astype(np.int64),
        K.STATE_GOALS: _with_claims(world.goals().astype(np.int64), fresh, w),
    }
    if candidates:
        builder = builder or CandidateBuilder()
        feats = np.zeros((n, candidates, N_FEATURES), dtype=np.float32)
        cand = np.full((n, candidates), -1, dtype=np.int64)
        cmask = np.zeros((n, candidates), dtype=bool)
        for i in asking if token_robots is None else [i for i in token_robots if i in asking]:
            claimed = {j: g for j, g in (fresh or {}).items() if j != i}
            feats[i], cand[i], cmask[i] = builder.tokens(world.view(i), claimed, candidates)
        out |= {K.CANDIDATE_FEATURES: feats, K.CANDIDATE_CELLS: cand, K.CANDIDATE_MASK: cmask}
    if sectors:
        sec_cells = np.full((n, sectors), -1, dtype=np.int64)
        sec_mask = np.zeros((n, sectors), dtype=bool)
        for i in asking:
            targets = world.targets(i)
            sec_cells[i], sec_mask[i] = sector_targets(tuple(cells[i]), targets.cells, targets.distances, w,
                                                       sectors)
        out |= {K.SECTOR_CELLS: sec_cells, K.SECTOR_MASK: sec_mask}
    if distances:
        out |= {K.TARGET_DISTANCE: dist,
                K.GOAL_DISTANCE: world.remaining_path().astype(np.float32).reshape(n, 1)}
    return {key[-1]: value for key, value in out.items()}


def _with_claims(goals: np.ndarray, fresh: dict[int, int] | None, w: int) -> np.ndarray:
    """The server's goals with this round's claims: the centralised critics see them at once."""
    for j, cell in (fresh or {}).items():
        goals[j] = divmod(int(cell), w)
    return goals


def observation_tensordict(arrays: dict[str, np.ndarray], device=None):
    """The TensorDict of `observe`'s arrays under their schema keys: ("agents", "observation", ...),
    ("agents", "action_mask"), ("agents", "acting") with batch (n,), and ("state", ...). The optional
    groups are included when the arrays hold them (``observe(world, distances=True)``, ...)."""
    import torch
    from tensordict import TensorDict

    n = arrays[K.ACTING[-1]].shape[0]
    tree: dict = {}
    for entry in entries(OBSERVED_GROUPS):
        if entry.name in arrays:
            node = tree
            for part in entry.key[:-1]:
                node = node.setdefault(part, {})
            value = torch.from_numpy(arrays[entry.name])
            node[entry.name] = value.to(device) if device is not None else value

    def nest(node: dict, agents: bool) -> TensorDict:
        return TensorDict({k: nest(v, agents) if isinstance(v, dict) else v for k, v in node.items()},
                          batch_size=(n,) if agents else ())

    return TensorDict({group: nest(node, group == K.AGENTS) for group, node in tree.items()}, device=device)
