"""What TBDE-Net training costs at a given size (default: the paper's, 222 x 222, 2 robots).

Measures, and prints as JSON on the last line:
- policy latency per decision: one robot's actor (trunk + LSTM + map head + masked argmax) on its
  observation, batch 1, on ``--latency-threads`` CPU threads (default 1) or the GPU;
- the team's actor step in the collector (every robot's policy, as in training);
- seconds per MADDPG update (batch ``--batch`` = slices x ``--slice-len``) on ``--threads``; for the
  per-candidate form also with the actor's towers on every robot's rows (``update_s_batch_all_rows``: the
  cost before `tbde.networks.agents.only_rows`), timed interleaved with the default;
- memory per stored transition in the compact replay buffer (both observations, LSTM state);
- episodes per hour = 3600 / (decision steps per episode x (env step + team actor step)
  + updates per episode x update time), with the nearest-frontier decision count on these maps.

    python bench/train_cost.py                      # the paper's configuration on this CPU
    python bench/train_cost.py --device cuda        # the same on a GPU
    python bench/train_cost.py --preset cpu_small   # the small preset's sizes
    python bench/train_cost.py --preset paper_tbde --slice-len 16   # TBDE-Net's pointer, MADDPG's form
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.envs import Compose, InitTracker, TransformedEnv

from tbde.cli.configs import CONFIG_DIR  # also registers the config schemas
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.methods import NearestFrontier
from tbde.methods.episode import run_episode
from tbde.networks import find_lstm, primer
from tbde.networks.factory import build_actor_critic, build_critic, env_options
from tbde.objectives import MADDPGLoss
from tbde.training.replay import make_replay_buffer, mark_segments
from tbde.world import ExplorationWorld, random_map

CONFIGS = CONFIG_DIR


def timed(fn, repeats: int, sync) -> float:
    fn()
    sync()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    sync()
    return (time.perf_counter() - t) / repeats


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--preset", default=None, help="a tbde/configs/preset preset (default: the paper's sizes)"
    )
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=2, help="CPU threads for the update")
    p.add_argument("--latency-threads", type=int, default=1)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--slice-len", type=int, default=8)
    p.add_argument("--updates", type=int, default=2, help="timed updates")
    p.add_argument("--steps", type=int, default=160, help="decision steps of rollout for the replay buffer")
    args = p.parse_args()
    over = [f"preset={args.preset}"] if args.preset else []
    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        cfg = OmegaConf.to_object(compose("train", overrides=over))
    dev = torch.device(args.device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    size = cfg.map_size
    model = cfg.model
    world_cfg = cfg.env
    n = world_cfg.n_robots
    torch.manual_seed(0)
    actor, critic = build_actor_critic(model, (size, size), n)
    actor.to(dev)
    critic.to(dev)
    n_params = {
        "actor_per_robot": sum(p.numel() for p in actor.parameters()) // (1 if model.share_params else n),
        "critic_per_robot": sum(p.numel() for p in critic.parameters())
        // (1 if model.share_params else n),
    }

    maps = [random_map(s, size=size) for s in range(3)]
    env = TransformedEnv(
        ExplorationEnv(maps, world_cfg, seed=0, **dataclasses.asdict(env_options(model))),
        Compose(InitTracker(), *([primer(actor, n)] if find_lstm(actor) is not None else [])),
    )
    with torch.no_grad():
        data = env.rollout(args.steps, actor.to("cpu"), break_when_any_done=False)
    actor.to(dev)

    # latency: one robot's policy (a 1-robot actor of the same sizes), and the team's step
    solo, _ = build_actor_critic(model, (size, size), 1)
    solo.to(dev).eval()
    td1 = data[0].exclude("next").clone()
    one = td1.clone()
    del one["agents"]
    one["agents"] = td1["agents"][:1].clone()
    for key in ("teammate_cell", "teammate_goal"):
        one["agents", "observation", key] = td1["agents", "observation", key][:1, :1].clone()
    one["agents", "observation", "teammate_age"] = td1["agents", "observation", "teammate_age"][
        :1, :1
    ].clone()
    torch.set_num_threads(args.latency_threads)
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        lat = timed(lambda: solo(one.to(dev)), 10, sync)
        team = timed(lambda: actor(td1.clone().to(dev)), 5, sync)

    # env step cost and decisions per episode (nearest frontier on the same maps; worlds built first,
    # and the first map's ground-truth labelling is warmed up, so only the episodes are timed)
    worlds = [ExplorationWorld(m, world_cfg) for m in maps]
    run_episode(worlds[0], NearestFrontier(), seed=0)
    t = time.perf_counter()
    nf = [run_episode(w, NearestFrontier(), seed=k) for k, w in enumerate(worlds)]
    env_step = (time.perf_counter() - t) / sum(m.decisions for m in nf)
    decisions = float(np.mean([m.decisions for m in nf]))

    # replay memory per transition
    rb = make_replay_buffer(args.steps, args.batch, args.slice_len, (size, size), seed=0)
    rb.extend(mark_segments(data))
    stored = rb.storage._storage
    per_transition = stored.bytes() / len(rb)
    raw = data[0].bytes()

    # update time
    torch.set_num_threads(args.threads)
    options = env_options(model)
    if options.candidates and cfg.algo.actor_loss in ("auto", "expected"):  # the critic the trainer builds
        critic = build_critic(model, (size, size), n, per_candidate=True).to(dev)
    loss = MADDPGLoss(actor, critic, cfg.algo)
    loss.set_reference()  # the KL term's pass runs when algo.kl_coeff > 0
    opt = torch.optim.Adam(loss.parameters(), lr=1e-3)

    def update(rows_only: bool = True):
        loss.deciding_rows_only = rows_only
        out = loss(rb.sample().to(dev))
        opt.zero_grad()
        (out["loss_actor"] + out["loss_value"]).backward()
        opt.step()

    both = [timed(lambda r=r: update(r), 1, sync) for _ in range(args.updates) for r in (True, False)]
    upd, upd_all = float(np.median(both[0::2])), float(np.median(both[1::2]))
    fpb, upb = int(cfg.collector.frames_per_batch), cfg.algo.updates_per_batch
    per_episode = decisions * (env_step + team) + decisions / fpb * upb * upd
    res = {
        "config": args.preset or "paper",
        "device": str(dev),
        "map": size,
        "robots": n,
        "params": n_params,
        "policy_latency_ms_per_decision": round(lat * 1e3, 2),
        "latency_threads": args.latency_threads,
        "team_actor_step_ms": round(team * 1e3, 2),
        "update_s_batch": round(upd, 3),
        "update_s_batch_all_rows": round(upd_all, 3),
        "batch": args.batch,
        "update_threads": args.threads,
        "bytes_per_transition_stored": int(per_transition),
        "bytes_per_transition_raw": int(raw),
        "env_step_ms": round(env_step * 1e3, 2),
        "decisions_per_episode_nf": round(decisions, 1),
        "updates_per_batch": upb,
        "frames_per_batch": fpb,
        "episodes_per_hour": round(3600 / per_episode, 1),
    }
    print(json.dumps(res))


if __name__ == "__main__":
    main()
