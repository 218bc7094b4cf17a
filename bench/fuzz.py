"""Fuzz the exploration world: random maps, configs, methods and seeds, with invariants after every step.

Episode i draws its whole case from seed ``--seed + i``: a map (the paper's generator, noise, rooms with
1-cell walls and narrow gaps, an office or corridor floor plan, or one of these written as a PNG / PGM /
ROS yaml in a temporary folder and loaded through `load_map`), a valid `WorldConfig` (every field over
its range: teams 1-8, LiDARs of 0.3 m up to 0.7 x the map, any comm, both frontier pipelines ...) and a method
(all of them, the learned ones with their shipped checkpoints, drawn less often). Each episode runs
`run_episode` in a worker process under a watchdog (``--timeout`` s, else a hang). After every step:
every robot's map and the global map agree with the ground truth where known, no known cell changes or
is forgotten, every robot stood on a cell where it fits at every tick, the time cap holds, rewards are
finite; every ``--rerun-every``-th episode is run again and must be identical.

    .venv/bin/python bench/fuzz.py --episodes 200 --workers 2       # CSV in runs/fuzz/, JSON on stdout
    .venv/bin/python bench/fuzz.py --replay 1234                    # one case, in this process, verbosely
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import multiprocessing as mp
import os
import pathlib
import sys
import tempfile
import time
import traceback
from collections import Counter
from multiprocessing.connection import wait

import numpy as np
from fuzz_cases import CLASSICAL, LEARNED, build_map, draw_case

CSV_COLUMNS = ["seed", "status", "outcome", "coverage", "time_s", "ticks", "steps", "decisions",
               "below_rule", "wall_s", "rerun", "method", "n_robots", "map_kind", "shape", "violations",
               "ignored", "error", "map", "config", "method_params"]


# ------------------------------------------------------------------------------------------ running a case
class Violation(AssertionError):
    """A broken invariant: kind (a short name, counted in the summary) and what was seen."""

    def __init__(self, kind: str, message: str):
        super().__init__(f"{kind}: {message}")
        self.kind, self.message = kind, message


class Checker:
    """The invariants, checked after reset, after every step, and at the end (`run_episode`'s on_step)."""

    def __init__(self, world, log=None, ignore=()):
        from tbde.world.cells import FREE, OBSTACLE
        from tbde.world.shortest_paths import disk_kernel, traversable_mask

        self.world, self.log, self.free, self.obstacle = world, log, FREE, OBSTACLE
        self.ignore, self.ignored = frozenset(ignore), Counter()  # kinds counted, not raised
        truth = world.grid.occupied
        self.truth = truth
        # Where a robot fits, computed here from the ground truth rather than read from the world.
        known = np.where(truth, OBSTACLE, FREE).astype(np.uint8)
        radius = world.config.robot_radius_m / world.grid.resolution
        self.fits = traversable_mask(known, disk_kernel(radius)) != 0
        self.prev = None
        self.steps = self.tick = 0
        self.max_steps = world._max_ticks + 2  # every step runs at least one tick
        self.results = []

    def wrap_step(self):
        step = self.world.step

        def checked_step(goals):
            result = step(goals)
            if not all(math.isfinite(v) for v in (result.reward, *result.reward_terms.values())):
                raise Violation("reward_not_finite", f"step {self.steps}: {result}")
            return result

        self.world.step = checked_step

    def _fail(self, kind: str, message: str) -> None:
        if kind not in self.ignore:
            raise Violation(kind, message)
        self.ignored[kind] += 1

    def __call__(self, world, goals) -> None:
        maps = [world.local_map(i) for i in range(world.n)] + [world.global_map]
        for k, m in enumerate(maps):
            who = "global map" if k == world.n else f"robot {k}'s map"
            wrong = ((m == self.free) & self.truth) | ((m == self.obstacle) & ~self.truth)
            if wrong.any():
                r, c = np.argwhere(wrong)[0]
                self._fail("known_cell_wrong", f"{who}: {int(wrong.sum())} cells, e.g. ({r}, {c}) = "
                           f"{m[r, c]} at t={world.time_s:.2f} s")
            if self.prev is not None:
                lost = (self.prev[k] != 0) & (m != self.prev[k])
                if lost.any() or np.count_nonzero(m) < np.count_nonzero(self.prev[k]):
                    self._fail("known_area_shrank", f"{who}: {int(lost.sum())} known cells changed or "
                               f"forgotten at t={world.time_s:.2f} s")
        self.prev = [m.copy() for m in maps]
        now = world._tick
        for i in range(world.n):  # the cell each robot stood on at every tick since the last check
            cells = world.trajectory(i)[self.tick:]
            for kind, ok, what in (("robot_on_obstacle", ~self.truth, "an obstacle"), ("robot_does_not_fit",
                                   self.fits, "nearer than its radius to an obstacle")):
                bad = ~ok[cells[:, 0], cells[:, 1]]
                if bad.any():
                    k = int(np.argmax(bad))
                    cell = tuple(map(int, cells[k]))
                    self._fail(kind, f"robot {i} at {cell}, tick {self.tick + k}: {what}")
        self.tick = now
        if world.time_s > world.max_time_s + 1e-9 or now > world._max_ticks:
            self._fail("time_cap", f"t={world.time_s} s > cap {world.max_time_s} s")
        if goals is not None:
            self.steps += 1
            if self.steps > self.max_steps:
                self._fail("step_cap", f"{self.steps} steps in {now} ticks")
        elif not world.done:
            self._fail("not_done", "the episode loop ended on a world that is not done")
        if self.log:
            self.log(f"t={world.time_s:8.2f} s  step {self.steps:4d}  coverage {world.coverage():.4f}  "
                     f"known {[int(np.count_nonzero(m)) for m in maps]}  goals {goals}")


def outcome_of(m) -> str:
    """The episode's outcome: the metrics' own `outcome` if they have one, else completed / truncated."""
    value = getattr(m, "outcome", None)
    if value is not None:
        return str(getattr(value, "value", value))
    return "completed" if m.completed else ("truncated" if m.truncated else "none")


_METHODS: dict = {}


def _method(spec: dict):
    """Classical methods are built per case; a learned one is loaded once per process and reused (its
    reset must forget the previous episode, which the reruns check)."""
    from tbde.methods.registry import make_method

    key = json.dumps(spec, sort_keys=True)
    if spec["name"] in CLASSICAL:
        return make_method(spec["name"], **spec["params"])
    if key not in _METHODS:
        _METHODS[key] = make_method(spec["name"], **spec["params"])
    return _METHODS[key]


def run_case(case: dict, rerun: bool = False, log=None, ignore=()) -> dict:
    """Run one case (twice with `rerun`: a fresh world, the method instance that ran the first); never raises.
    Violations of the kinds in `ignore` are counted in "ignored" and the episode goes on."""
    from tbde.config import ConfigError
    from tbde.world.config import WorldConfig
    from tbde.world.maps import MapError
    from tbde.world.types import PlacementError

    out = {"seed": case["seed"], "status": "ok", "violations": [], "error": "", "rerun": rerun, "ignored": {}}
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="tbde-fuzz-") as tmp:
            grid, problem = build_map(case["map"], tmp)
        if problem:
            out["violations"].append(("map_import", problem))
        method = _method(case["method"])
        first = _episode(case, grid, WorldConfig(**case["config"]), method, log, ignore)
        out.update(first[0])
        if rerun:
            second = _episode(case, grid, WorldConfig(**case["config"]), method, None, ignore)
            if second[1] != first[1]:
                out["violations"].append(("rerun_differs", f"{first[0]} vs {second[0]}"))
    except Violation as v:
        out["violations"].append((v.kind, v.message))
    except (PlacementError, MapError, ConfigError) as err:  # a config the world refuses, with its reason
        out.update(status="refused", error=f"{type(err).__name__}: {err}")
    except Exception as err:  # noqa: BLE001 - every other error is a crash, reported with its traceback
        out.update(status="crash", error=f"{type(err).__name__}: {err}\n{traceback.format_exc()}")
    if out["violations"] and out["status"] == "ok":
        out["status"] = "violation"
    out["wall_s"] = round(time.perf_counter() - t0, 3)
    return out


def _episode(case, grid, config, method, log, ignore):
    from tbde.methods.episode import run_episode
    from tbde.world.world import ExplorationWorld

    if case["method"]["name"] in LEARNED:
        import torch

        torch.manual_seed(case["seed"])  # greedy=False samples
    world = ExplorationWorld(grid, config, seed=case["world_seed"])
    checker = Checker(world, log, ignore)
    checker.wrap_step()
    m = run_episode(world, method, on_step=checker)
    if np.any(np.diff(m.progress_coverage) < 0):
        raise Violation("known_area_shrank", "the explored fraction fell between two ticks")
    if m.completed and m.truncated:
        raise Violation("outcome_flags", "completed and truncated both set")
    row = {"outcome": outcome_of(m), "coverage": round(m.coverage, 5), "time_s": round(m.time_s, 3),
           "ticks": world._tick, "steps": checker.steps, "decisions": m.decisions,
           "ignored": dict(checker.ignored),
           "below_rule": bool(m.completed and config.completion_coverage is not None
                              and m.coverage < config.completion_coverage)}
    digest = hashlib.sha1(json.dumps(m.summary(), sort_keys=True, default=str).encode())
    for a in (m.progress_coverage, world.global_map, *(world.trajectory(i) for i in range(world.n))):
        digest.update(np.ascontiguousarray(a).tobytes())
    return row, digest.hexdigest()


# -------------------------------------------------------------------------------------- workers and watchdog
WARM_UP = {"seed": 0, "world_seed": 0, "config": {"n_robots": 2, "sensor_range_m": 1.5},
           "map": {"kind": "paper", "seed": 1, "resolution": 0.1, "size": [40, 40], "n_obstacles": None},
           "method": {"name": "nearest_frontier", "params": {}}}


def _worker(conn) -> None:
    import torch

    torch.set_num_threads(1)
    run_case(WARM_UP)  # imports and numba's caches loaded before the first case: its clock starts warm
    conn.send("ready")
    while (msg := conn.recv()) is not None:
        conn.send(run_case(*msg))


class Pool:
    """Worker processes, each running one case at a time; a case past its deadline is a hang: its worker
    is killed and replaced. A worker's start-up (imports) is not charged to any case."""

    def __init__(self, workers: int, timeout_s: float):
        self.ctx, self.timeout_s = mp.get_context("spawn"), timeout_s
        self.slots = [self._spawn() for _ in range(workers)]

    def _spawn(self) -> dict:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker, args=(child,), daemon=True)
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "case": None, "deadline": math.inf, "budget": 0.0,
                "ready": False}

    def _replace(self, slot: dict) -> None:
        slot["proc"].kill()
        slot["proc"].join()
        slot["conn"].close()
        slot.update(self._spawn())

    def run(self, jobs):
        """Yield a result for every (case, rerun) of `jobs`, in the order they finish."""
        jobs, busy, more = iter(jobs), 0, True
        while True:
            for slot in self.slots:
                if more and slot["ready"] and slot["case"] is None:
                    job = next(jobs, None)
                    if job is None:
                        more = False
                        break
                    slot["conn"].send(job)
                    slot["case"], slot["budget"], busy = job, self.timeout_s * (2 if job[1] else 1), busy + 1
                    slot["deadline"] = time.monotonic() + slot["budget"]
            if busy == 0 and not more:
                return
            left = min(s["deadline"] for s in self.slots) - time.monotonic()
            ready = wait([s["conn"] for s in self.slots], None if math.isinf(left) else max(0.0, left))
            now = time.monotonic()
            for slot in self.slots:
                case, failure = slot["case"], None
                if slot["conn"] in ready:
                    try:
                        msg = slot["conn"].recv()
                    except (EOFError, OSError):
                        failure = ("crash", f"worker died (exit code {slot['proc'].exitcode})")
                    else:
                        if msg == "ready":
                            slot["ready"] = True
                            continue
                        slot["case"], slot["deadline"], busy = None, math.inf, busy - 1
                        yield msg
                        continue
                elif case is not None and now >= slot["deadline"]:
                    failure = ("hang", f"no result within {slot['budget']:g} s (watchdog)")
                if failure is None:
                    continue
                if case is None:  # died while starting
                    raise RuntimeError(f"a fuzz worker failed to start: {failure[1]}")
                spent = now - slot["deadline"] + slot["budget"]
                self._replace(slot)
                busy -= 1
                yield {"seed": case[0]["seed"], "status": failure[0], "error": failure[1], "violations": [],
                       "rerun": case[1], "wall_s": round(spent, 3)}

    def close(self) -> None:
        for slot in self.slots:
            try:
                slot["conn"].send(None)
            except OSError:
                pass
        for slot in self.slots:
            slot["proc"].join(5)
            if slot["proc"].is_alive():
                slot["proc"].kill()
                slot["proc"].join()


# ------------------------------------------------------------------------------------------ the run
def _row(case: dict, result: dict) -> dict:
    m = case["map"]
    return {**{k: result.get(k, "") for k in CSV_COLUMNS}, "method": case["method"]["name"],
            "n_robots": case["config"]["n_robots"],
            "map_kind": m["kind"] + (f":{m['format']}" if "format" in m else ""),
            "shape": "x".join(map(str, m.get("size", [222, 222]))),
            "violations": "; ".join(f"{k}: {v}" for k, v in result["violations"])[:2000],
            "ignored": json.dumps(result.get("ignored") or {}), "error": result["error"][:4000],
            "map": json.dumps(m), "config": json.dumps(case["config"]),
            "method_params": json.dumps(case["method"]["params"])}


def fuzz(episodes: int, seed: int = 0, workers: int = 1, out: str = "runs/fuzz", timeout_s: float = 300.0,
         rerun_every: int = 10, learned_share: float = 0.12, progress: bool = True, ignore=()) -> dict:
    """Run `episodes` cases (seeds `seed` ..), write their CSV to `out`, return the summary. workers=0
    runs them in this process without a watchdog (tests, debugging); `ignore`: see run_case."""
    from tqdm import tqdm

    folder = pathlib.Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    cases = {seed + i: draw_case(seed + i, learned_share) for i in range(episodes)}
    jobs = ((cases[s], (s - seed) % rerun_every == 0, None, tuple(ignore)) for s in cases)
    counts = {k: Counter() for k in ("status", "violations", "outcomes", "methods", "maps", "refused",
                                     "ignored")}
    failures = {"crash": [], "hang": [], "violation": [], "ignored": []}
    rows, below, t0 = [], 0, time.perf_counter()
    bar = tqdm(total=episodes, unit="ep", desc="fuzz", file=sys.stderr, disable=not progress, smoothing=0.05)
    pool = Pool(workers, timeout_s) if workers > 0 else None
    with open(folder / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, CSV_COLUMNS)
        writer.writeheader()
        try:
            for result in pool.run(jobs) if pool else (run_case(*job) for job in jobs):
                case = cases[result["seed"]]
                rows.append(row := _row(case, result))
                writer.writerow(row)
                f.flush()
                status = result["status"]
                counts["status"][status] += 1
                counts["methods"][row["method"]] += 1
                counts["maps"][row["map_kind"].split(":")[0]] += 1
                counts["violations"].update(k for k, _ in result["violations"])
                counts["ignored"].update(list(result.get("ignored", {})))  # episodes, not ticks
                if result.get("ignored"):
                    failures["ignored"].append(result["seed"])
                if status in failures:
                    failures[status].append(result["seed"])
                if status == "refused":
                    counts["refused"][result["error"][:60]] += 1
                if "outcome" in result:
                    counts["outcomes"][result["outcome"]] += 1
                    below += bool(result.get("below_rule"))
                c = counts["status"]
                bar.set_postfix(crash=c["crash"], hang=c["hang"], bad=c["violation"], refused=c["refused"],
                                refresh=False)
                bar.update()
        finally:
            bar.close()
            if pool:
                pool.close()
    wall = time.perf_counter() - t0
    summary = {
        "episodes": episodes, "seed": seed, "workers": workers, "ok": counts["status"]["ok"],
        "crashes": counts["status"]["crash"], "hangs": counts["status"]["hang"],
        "violations": counts["status"]["violation"], "violations_by_kind": dict(counts["violations"]),
        "ignored_episodes_by_kind": dict(counts["ignored"]),
        "refused": counts["status"]["refused"], "refused_by_reason": dict(counts["refused"].most_common(8)),
        "reruns": sum(bool(r["rerun"]) for r in rows), "outcomes": dict(counts["outcomes"]),
        "completed_below_rule": below, "methods": dict(counts["methods"]), "maps": dict(counts["maps"]),
        "failure_seeds": {k: sorted(v) for k, v in failures.items()},
        "wall_s": round(wall, 1), "episodes_per_min": round(60 * episodes / max(wall, 1e-9), 1),
        "csv": str(folder / "episodes.csv"),
    }
    (folder / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def replay(seed: int, learned_share: float) -> dict:
    """Run case `seed` in this process, logging every step to stderr; the traceback of a crash included."""
    case = draw_case(seed, learned_share)
    print(json.dumps(case, indent=1), file=sys.stderr)
    result = run_case(case, rerun=True, log=lambda line: print(line, file=sys.stderr))
    print(result.pop("error", ""), file=sys.stderr)
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0, help="episode i draws its case from seed + i")
    p.add_argument("--workers", type=int, default=1, help="worker processes (0: this one, no watchdog)")
    p.add_argument("--out", default="runs/fuzz", help="folder for episodes.csv and summary.json")
    p.add_argument("--timeout", type=float, default=300.0, help="wall s per episode before it is a hang")
    p.add_argument("--rerun-every", type=int, default=10, help="rerun every k-th episode and compare")
    p.add_argument("--learned-share", type=float, default=0.12, help="share of learned-method episodes")
    p.add_argument("--replay", type=int, default=None, metavar="SEED", help="rerun one case verbosely")
    p.add_argument("--ignore", default="", help="violation kinds to count without stopping the episode (a,b)")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.replay is not None:
        result = replay(args.replay, args.learned_share)
        print(json.dumps(result))
        sys.exit(0 if result["status"] in ("ok", "refused") else 1)
    summary = fuzz(args.episodes, args.seed, args.workers, args.out, args.timeout, max(1, args.rerun_every),
                   args.learned_share, ignore=[k for k in args.ignore.split(",") if k])
    print(json.dumps(summary))
    sys.exit(1 if summary["crashes"] or summary["hangs"] or summary["violations"] else 0)


if __name__ == "__main__":
    main()
