"""Hostile input for the planner API (issue 20): random ROS-style grids, poses, messages, ``asking`` and
clocks, valid and malformed, over episodes of 1 to 3 plan() calls (half of them well formed, the others with
one fault: a bad frame, grid, pose, message, ``asking`` or clock, one robot's grid in another frame, a frame
change without reset()).

Every call ends one of two ways: a `ConfigError` whose message starts with the field it names
("<field> must be ..."), or a dict with a goal (or None) for exactly the robots asked, each goal the centre
of a cell inside the map that the robot's map marks free (its raw grid free, or unknown under the robot's
own footprint, which the planner takes as free) and that the grid world would accept: reachable from the
robot with the inflation (the rule of `ExplorationWorld.step`). Nothing else: no other exception and no
numpy RuntimeWarning (they are errors here). A well-formed call is never refused (but for a robot wider
than the map in cells), nor a frame change without reset() accepted.

Deterministic (``derandomize=True``). Marked slow: make test runs FAST_EXAMPLES episodes of the
classical methods and FAST_LEARNED of each learned one (about 12 s in all); ``TBDE_FUZZ_EXAMPLES=N``
runs N and N // 10. With ``-s`` each test prints how many episodes and calls ran and how each
kind of call ended, e.g.
``TBDE_FUZZ_EXAMPLES=20000 .venv/bin/python -m pytest tests/test_planner_fuzz.py -s -q``.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tbde.config import ConfigError
from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
from tbde.planner.api import ESCAPE_RADII
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.shortest_paths import (
    PathsFrom,
    Planner,
    disk_kernel,
    disk_offsets,
    nearest_traversable,
    traversable_mask,
)

FAST_EXAMPLES, FAST_LEARNED = 500, 25
LONG = int(os.environ.get("TBDE_FUZZ_EXAMPLES", "0"))
EXAMPLES = LONG or FAST_EXAMPLES
LEARNED_EXAMPLES = max(LONG // 10, FAST_LEARNED) if LONG else FAST_LEARNED

#: "<field> must be": the fields a planner input error may name.
FIELD = re.compile(r"^(grid\.(data|width|height|resolution|origin)|grids(\[\d+\])?(\.resolution)?|"
                   r"poses(\[\d+\])?|messages(\.(position|goal|age_s)(\[\d+\]\[\d+\])?)?|asking(\[\d+\])?|"
                   r"time_s) must be ")

BAD_NUMBERS = [math.nan, math.inf, -math.inf, True, False, "0.1", None, 0.0, -1.0]


def _settings(n):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=list(HealthCheck))


# --------------------------------------------------------------------------------------------- the cases
@st.composite
def knowledge(draw, h, w):
    """A map in the world's encoding: a walled room, noise, and a part not yet seen."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    known = np.full((h, w), FREE, dtype=np.uint8)
    if draw(st.booleans()):
        known[0, :] = known[-1, :] = known[:, 0] = known[:, -1] = OBSTACLE
    known[rng.random((h, w)) < draw(st.sampled_from([0.0, 0.05, 0.2, 0.6]))] = OBSTACLE
    r0, c0 = rng.integers(0, h), rng.integers(0, w)
    known[r0: r0 + rng.integers(0, h + 1), c0: c0 + rng.integers(0, w + 1)] = UNKNOWN
    known[rng.random((h, w)) < draw(st.sampled_from([0.0, 0.02, 0.3]))] = UNKNOWN
    return known


def ros_values(rng, known, thresholds):
    """ROS data (int8, ROS rows) reading back as ``known``: values in each class's range."""
    occ, free = thresholds
    data = np.full(known.shape, -1, dtype=np.int16)
    is_free, is_occ, unknown = known == FREE, known == OBSTACLE, known == UNKNOWN
    data[is_free] = rng.integers(0, free + 1, int(is_free.sum()))
    data[is_occ] = rng.integers(occ, 101, int(is_occ.sum()))
    if occ - free > 1:  # uncertain values read as unknown too
        some = unknown & (rng.random(known.shape) < 0.3)
        data[some] = rng.integers(free + 1, occ, int(some.sum()))
    return data[::-1].astype(np.int8)


GRID_FAULTS = ["transposed", "two_rows", "short", "float", "bool", "101", "-2", "3d", "str", "width",
               "height"]


@st.composite
def grid_args(draw, h, w, res, origin, known, thresholds, bad=False):
    """(OccupancyGrid keywords for a map, whether they hold a fault); ``bad``: a fault in its data, width or
    height (some, e.g. a square map transposed, are none)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    data = ros_values(rng, known, thresholds)
    args = dict(data=data.ravel() if draw(st.booleans()) else data, width=w, height=h, resolution=res,
                origin=origin)
    kind = draw(st.sampled_from(GRID_FAULTS)) if bad else draw(st.sampled_from(["ok"] * 5 + ["list"]))
    if kind == "transposed":
        args["data"] = data.T.copy()
        kind = "ok" if h == w else kind
    elif kind == "two_rows":
        args["data"] = data.reshape(2, -1) if data.size % 2 == 0 else data.reshape(1, -1)
    elif kind == "short":
        args["data"] = data.ravel()[:-1]
    elif kind == "float":
        args["data"] = data.astype(np.float32)
    elif kind == "bool":
        args["data"] = data > 0
    elif kind in ("101", "-2"):
        bad = data.ravel().astype(np.int16)
        bad[rng.integers(bad.size)] = int(kind)
        args["data"] = bad
    elif kind == "3d":
        args["data"] = data[..., None]
    elif kind == "list":
        args["data"] = data.tolist()
    elif kind == "str":
        args["data"] = "\x00" * data.size
    elif kind in ("width", "height"):
        args[kind] = draw(st.sampled_from([True, 2, float(args[kind]), -1, "8"]))
    elif bad:  # np.int64 sizes are fine
        args["width"], args["height"] = np.int64(w), np.int32(h)
        kind = "ok"
    return args, kind not in ("ok", "list")


BAD_RESOLUTIONS = [1e-9, 1e300, 1000.001, *BAD_NUMBERS]
BAD_ORIGINS = [(math.nan, 0.0), (0.0,), "ab", (True, 0.0), (1e300, 0.0), None, ("1", "2"), 3.0]


@st.composite
def frames(draw, learned, bad=False):
    """(height, width, resolution, origin); ``bad``: a resolution or origin that is refused."""
    lo = 16 if learned else 3
    h, w = draw(st.integers(lo, lo + 20)), draw(st.integers(lo, lo + 20))
    res = draw(st.one_of(st.sampled_from([0.05, 0.1, 0.1, 0.25, np.float32(0.05)]), st.floats(0.02, 1.0)))
    if draw(st.integers(0, 19)) == 0:  # the coarsest, or too fine for most maps
        res = draw(st.sampled_from([1000.0, 0.001]))
    if bad:
        res = draw(st.sampled_from([0.05, 0.1]))
    origin = draw(st.one_of(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), st.just((0.0, 0.0)),
                            st.just(np.array([1.0, -2.0])), st.just([-3, 4])))
    if bad and draw(st.booleans()):
        res = draw(st.sampled_from(BAD_RESOLUTIONS))
    elif bad:
        origin = draw(st.sampled_from(BAD_ORIGINS))
    return h, w, res, origin


def metres(h, w, res, origin, rc, rng):
    """A point in cell (row, col) of a well-formed frame (jittered inside it)."""
    x0, y0 = float(origin[0]), float(origin[1])
    return (x0 + (rc[1] + rng.uniform(0.05, 0.95)) * res,
            y0 + (h - 1 - rc[0] + rng.uniform(0.05, 0.95)) * res)


POSE_FAULTS = ["short", "bool", "str", "flat", "ragged", "outside", "nan"]


@st.composite
def poses_for(draw, n, frame, maps, bad=False):
    """Poses on free cells of the robots' maps (else anywhere in the map); ``bad``: a fault."""
    h, w, res, origin = frame
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(POSE_FAULTS)) if bad else draw(st.sampled_from(["ok"] * 4 + ["yaw", "list"]))
    spoilt = draw(st.integers(0, n - 1))
    out = []
    for i in range(n):
        free = np.argwhere(maps[i] == FREE)
        where = kind if kind in ("outside", "nan") and i == spoilt else \
            draw(st.sampled_from(["free"] * 5 + ["any"]))
        if where == "free" and len(free):
            out.append(metres(h, w, res, origin, free[rng.integers(len(free))], rng))
        elif where == "outside":
            out.append((float(origin[0]) - res * rng.uniform(0.01, 5),
                        float(origin[1]) + rng.uniform(0, h) * res))
        elif where == "nan":
            out.append((math.nan, 0.0))
        else:
            out.append(metres(h, w, res, origin, (rng.integers(h), rng.integers(w)), rng))
    poses = np.array(out)
    if kind == "yaw":
        return np.concatenate([poses, rng.uniform(-3, 3, (n, 1))], axis=1)
    if kind == "list":
        return [tuple(p) for p in poses]
    if kind == "short":
        return poses[:-1]
    if kind == "bool":
        return poses > 0
    if kind == "str":
        return poses.astype(str)
    if kind == "flat":
        return poses.ravel()
    if kind == "ragged":
        return [tuple(p) for p in poses[:-1]] + [(1.0,)]
    return poses


MESSAGE_FAULTS = ["shape", "bool", "nan_age", "position_out", "position_nan", "position_half", "goal_out",
                  "goal_half", "not_messages"]


@st.composite
def messages_for(draw, n, frame, poses, bad=False):
    """None, or a function making the messages (they may refuse): everyone in contact, or some heard and some
    not; ``bad``: a fault."""
    h, w, res, origin = frame
    kind = draw(st.sampled_from(MESSAGE_FAULTS if bad else ["none", "contact", "heard", "heard"]))
    if kind == "none":
        return None
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    try:
        xy = np.asarray(poses, dtype=np.float64)[:, :2]
        xy = np.broadcast_to(xy, (n, n, 2)).copy() if xy.shape == (n, 2) else None
    except (TypeError, ValueError, IndexError):
        xy = None
    if xy is None:
        xy = np.zeros((n, n, 2))

    def points(choices):
        out = np.zeros((n, n, 2))
        for i in range(n):
            for j in range(n):
                pick = draw(st.sampled_from(choices))
                if pick == "in":
                    out[i, j] = metres(h, w, res, origin, (rng.integers(h), rng.integers(w)), rng)
                elif pick == "pose":
                    out[i, j] = xy[i, j]
                elif pick == "nan":
                    out[i, j] = math.nan
                elif pick == "half":
                    out[i, j] = (math.nan, 1.0)
                else:  # outside
                    out[i, j] = (float(origin[0]) + (w + rng.uniform(0.01, 3)) * res, float(origin[1]))
        return out

    goals = points(["nan"] * 4 + ["in"] * 3)
    if kind == "contact":
        return lambda: TeamMessages.in_contact(xy[0], goals[0])
    age = rng.choice([0.0, 0.0, 2.5, math.inf], (n, n))
    np.fill_diagonal(age, 0.0)
    pos = points(["pose"] * 6 + ["in"])
    never = ~np.isfinite(age)
    pos[never] = np.where(rng.random((int(never.sum()), 1)) < 0.7, math.nan, pos[never])
    i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
    if kind == "position_out":
        pos[i, j] = (float(origin[0]) + (w + rng.uniform(0.01, 3)) * res, float(origin[1]))
    elif kind == "position_nan":
        pos[i, j], age[i, j] = math.nan, draw(st.sampled_from([0.0, 1.0]))
    elif kind == "position_half":
        pos[i, j] = (math.nan, float(origin[1]))
    elif kind == "goal_out":
        goals[i, j] = (float(origin[0]), float(origin[1]) - rng.uniform(0.01, 3) * res)
    elif kind == "goal_half":
        goals[i, j] = (float(origin[0]), math.nan)
    elif kind == "nan_age":
        age[i, j] = math.nan
    elif kind == "shape":
        return lambda: TeamMessages(pos[..., :1], goals, age)
    elif kind == "bool":
        return lambda: TeamMessages(pos > 0, goals, age)
    elif kind == "not_messages":
        return lambda: (pos, goals, age)
    return lambda: TeamMessages(pos, goals, age)


ASKING_BAD = [[0.5], [True], ["0"], 1, "0", [[0]], {0: 1}, [-1], [0, 0], np.array([0.0]), np.array(0)]
TIME_BAD = [math.nan, math.inf, -1.0, "x", True, None, np.array([1.0])]


@st.composite
def asking_for(draw, n, bad=False):
    if bad:
        return draw(st.sampled_from(ASKING_BAD + [[n]]))
    if draw(st.booleans()):
        return None
    robots = draw(st.lists(st.integers(0, n - 1), unique=True, min_size=int(draw(st.integers(0, 5)) > 0),
                           max_size=n))
    box = draw(st.sampled_from([list, tuple, np.array, set, lambda r: [np.int64(v) for v in r]]))
    return box(robots) if robots or box is not np.array else np.array([], dtype=np.int64)


FAULTS = ["frame", "grid", "grids_frame", "poses", "messages", "asking", "time_s"]


@st.composite
def episodes(draw, n_robots, learned=False):
    """(n, planner keywords, [calls]); a call is (its fault or None, grid keywords per robot, poses, messages,
    asking, time_s, reset first). Half the calls are well formed; the others have one fault."""
    n = draw(st.sampled_from(n_robots))
    thresholds = draw(st.sampled_from([(65, 19), (51, 50)]))  # map_server's, the physics harness's
    params = dict(robot_radius_m=draw(st.sampled_from([0.05, 0.15, 0.3])),
                  min_frontier_size=draw(st.sampled_from([1, 3, 10])),
                  frontier_pipeline=draw(st.sampled_from(["robust", "robust", "paper"])),
                  occupied_threshold=thresholds[0], free_threshold=thresholds[1])
    frame = draw(frames(learned))
    calls, clock = [], 0.0
    for k in range(draw(st.integers(1, 3))):
        fault = draw(st.sampled_from([None] * len(FAULTS) + FAULTS))
        if fault == "grids_frame" and n == 1:
            fault = None
        reset = k > 0 and draw(st.integers(0, 4)) == 0
        if k > 0 and draw(st.integers(0, 5)) == 0:  # a new frame: refused unless reset first
            frame = draw(frames(learned))
            fault = fault or (None if reset else "new_frame")
        this = draw(frames(learned, bad=True)) if fault == "frame" else frame
        h, w, res, origin = this
        base = draw(knowledge(h, w))
        maps, grids = [], []
        spoilt = draw(st.integers(min(1, n - 1), n - 1))  # grids[0] sets the frame: another robot's is spoilt
        for i in range(n):
            own = base.copy()
            if i and draw(st.booleans()):  # a robot that knows less
                own[: draw(st.integers(0, h)), :] = UNKNOWN
            maps.append(own)
            if fault == "grids_frame" and i == spoilt:  # one robot's grid in another frame
                other = draw(frames(learned))
                if other[:3] == this[:3] and np.allclose(other[3], this[3]):
                    fault = None
                h2, w2, res2, origin2 = other
                grids.append(draw(grid_args(h2, w2, res2, origin2, draw(knowledge(h2, w2)), thresholds))[0])
            else:
                args, spoilt_grid = draw(grid_args(h, w, res, origin, own, thresholds,
                                                   bad=fault == "grid" and i == spoilt))
                if fault == "grid" and i == spoilt and not spoilt_grid:
                    fault = None
                grids.append(args)
        try:
            poses = draw(poses_for(n, this, maps, bad=fault == "poses"))
        except (TypeError, ValueError, IndexError):  # a malformed frame: any poses do
            poses = np.zeros((n, 2))
        try:
            messages = draw(messages_for(n, this, poses, bad=fault == "messages"))
        except (TypeError, ValueError, IndexError):  # a malformed frame
            messages = None
        asking = draw(asking_for(n, bad=fault == "asking"))
        if reset:
            clock = draw(st.floats(0.0, 5.0))
        if fault == "time_s":  # back in time, or not a time at all
            time_s = clock - draw(st.floats(0.5, 5.0)) if clock > 1 and draw(st.booleans()) \
                else draw(st.sampled_from(TIME_BAD))
        else:
            clock += draw(st.floats(0.0, 20.0))
            time_s = draw(st.sampled_from([clock, np.float64(clock)]))
        calls.append((fault, grids, poses, messages, asking, time_s, reset))
    return n, params, calls


# ------------------------------------------------------------------------------------------ the checks
def named_field(err: ConfigError) -> None:
    assert FIELD.match(str(err)), f"a ConfigError that names no field: {err}"


def check_goals(planner: ExplorationPlanner, grids, poses, asking, out) -> None:
    """Goals for exactly the asked robots; each the centre of a free cell of its map that it can reach."""
    n = planner.n
    asked = sorted(range(n) if asking is None else (int(a) for a in asking))
    assert isinstance(out, dict) and sorted(out) == asked, (out, asked)
    frame = grids[0]
    h, w = frame.shape
    occ, free = planner.thresholds
    radius = planner.config.robot_radius_m / frame.resolution
    poses = np.asarray(poses, dtype=np.float64)
    for robot, goal in out.items():
        if goal is None:
            continue
        assert isinstance(goal, tuple) and len(goal) == 2 and all(isinstance(v, float) for v in goal), goal
        assert bool(frame.contains(goal)), f"robot {robot}'s goal {goal} is outside the map"
        r, c = frame.cell_of(goal)
        assert np.allclose(frame.centre_of(r, c), goal), (goal, (r, c))
        known = grids[robot].known_map(occ, free)
        me = frame.cell_of(poses[robot])
        foot = disk_offsets(radius) + np.array(me)
        foot = foot[(foot[:, 0] >= 0) & (foot[:, 0] < h) & (foot[:, 1] >= 0) & (foot[:, 1] < w)]
        under = known[foot[:, 0], foot[:, 1]] == UNKNOWN
        known[foot[under, 0], foot[under, 1]] = FREE  # the floor under the robot
        assert known[r, c] != OBSTACLE, f"robot {robot}'s goal {goal} (cell {(r, c)}) is an obstacle"
        assert known[r, c] == FREE, f"robot {robot}'s goal {goal} (cell {(r, c)}) is unknown in its map"
        trav = traversable_mask(known, disk_kernel(radius))
        reach = max(1, math.ceil(ESCAPE_RADII * planner.config.robot_radius_m / frame.resolution))
        paths = PathsFrom(Planner((h, w)), trav, nearest_traversable(trav, me, reach))
        assert paths.can_reach(r * w + c), f"robot {robot}'s goal {goal} (cell {(r, c)}) is not reachable"


def run_episode(planner: ExplorationPlanner, calls, tally: Counter) -> None:
    """The calls in turn, each ending in goals that pass `check_goals` or a ConfigError naming its field."""
    episode_frame, clock = None, 0.0  # the frame of the first call the planner took since its reset, its time
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for fault, grid_kwargs, poses, messages, asking, time_s, reset in calls:
            if reset:
                planner.reset()
                episode_frame, clock = None, 0.0
            if fault == "time_s" and isinstance(time_s, float) and clock <= time_s < math.inf:
                fault = None  # back in time from a call that was refused: not back from the planner's clock
            try:
                grids = [OccupancyGrid(**kw) for kw in grid_kwargs]
                if fault in (None, "new_frame"):  # another frame than the one the planner took: refused
                    moved = episode_frame is not None and not grids[0].same_frame(episode_frame)
                    fault = "new_frame" if moved else None
                out = planner.plan(grids, poses, messages and messages(), asking=asking, time_s=time_s)
            except ConfigError as err:
                named_field(err)
                # a well-formed call may only be refused for a robot wider than the map (in cells)
                tiny = fault is None and str(err).startswith("grids[0].resolution")
                tally[fault, "too fine" if tiny else "refused"] += 1
                if fault is None and not tiny:
                    tally["well formed, refused: " + str(err)[:300]] += 1
                continue
            episode_frame, clock = episode_frame or grids[0], time_s
            check_goals(planner, grids, poses, asking, out)
            end = "goals" if any(g is not None for g in out.values()) else "none" if out else "empty"
            tally[fault, end] += 1


def _fuzz(methods, n_robots, examples, learned=False, cache=False):
    tally = Counter()
    planners: dict = {}

    @_settings(examples)
    @given(method=st.sampled_from(methods), episode=episodes(n_robots, learned))
    def one(method, episode):
        n, params, calls = episode
        if cache:  # learned planners load a checkpoint: one per (method, team), reset per episode
            key = (method, n)
            if key not in planners:
                planners[key] = ExplorationPlanner(method, n, min_frontier_size=3)
            planner = planners[key]
            planner.reset()
        else:
            planner = ExplorationPlanner(method, n, **params)
        tally["episodes"] += 1
        run_episode(planner, calls, tally)

    one()
    episodes_run = tally.pop("episodes")
    calls = sum(v for k, v in tally.items() if isinstance(k, tuple))
    print(f"\n{methods}: {episodes_run} episodes, {calls} plan() calls (goals: some robot got "
          "one; none: all got None; empty: asking=[]):")
    for fault in [None, *FAULTS, "new_frame"]:
        row = {end: tally[fault, end] for end in ("goals", "none", "empty", "refused", "too fine")
               if tally[fault, end]}
        print(f"  {fault or 'well formed'}: {row}")
    assert tally[None, "goals"] > 0, tally
    assert tally[None, "refused"] == 0, [k for k in tally if isinstance(k, str)]
    taken = [(f, end) for f in [*FAULTS, "new_frame"] for end in ("goals", "none", "empty") if tally[f, end]]
    assert not taken, f"calls with a fault were taken: {taken}"
    if not learned:  # a few cases only for the learned methods
        assert all(tally[f, "refused"] > 0 for f in FAULTS), tally
    return tally


@pytest.mark.slow  # 500 episodes: every fault must be met and refused
def test_fuzz_classical_methods():
    _fuzz(["nearest_frontier", "random_frontier"], [1, 2, 3], EXAMPLES)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["dme_drl", "tbde_net"])
def test_fuzz_learned_methods(method):
    _fuzz([method], [2, 3], LEARNED_EXAMPLES, learned=True, cache=True)
