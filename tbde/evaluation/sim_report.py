"""Table 3 of a tbde-sim sweep (table3.md, with intervals and the grid-world ratios on the same maps), the
Figure 10-like path plot and a video of one episode."""

from __future__ import annotations

import math
import pathlib

import numpy as np

from tbde.evaluation.plotting import pyplot, save_figure
from tbde.evaluation.report import BASELINE, mean_ci, ratio_of_means
from tbde.evaluation.video import FrameRecorder, write_video

# Table 3 of the paper (Vrep, ROS move_base with TEB): team size -> row -> (time s, distance m). Nearest
# frontier is our algorithm of the same name and sits beside our row; the paper's TBDE-Net is a row of
# its own (our tbde_net runs another network: the checkpoint it was given), shown under ours.
PAPER_TBDE_NET = "TBDE-Net (paper)"
PAPER_TABLE3 = {
    2: {PAPER_TBDE_NET: (31.2, 78.7), "nearest_frontier": (39.1, 89.9)},
    3: {PAPER_TBDE_NET: (25.6, 99.3), "nearest_frontier": (26.3, 103.7)},
    4: {PAPER_TBDE_NET: (23.5, 107.1), "nearest_frontier": (27.2, 127.3)},
}


def _by_task(rows: list[dict], engine: str) -> dict[tuple, dict]:
    return {
        (r["method"], int(r["team_size"]), r["map_id"], int(r["run"])): r
        for r in rows
        if r["engine"] == engine
    }


def paired(rows: list[dict], method: str, n: int, key: str, engine: str, baseline: str = BASELINE):
    """(method's, baseline's) ``key`` in ``engine`` on the same (map, run), both completed."""
    tasks = _by_task(rows, engine)
    ours, theirs = [], []
    for (m, team, map_id, run), r in tasks.items():
        b = tasks.get((baseline, team, map_id, run))
        both = b is not None and r["outcome"] == b["outcome"] == "completed" and float(b[key]) > 0
        if m == method and team == n and both:
            ours.append(float(r[key]))
            theirs.append(float(b[key]))
    return np.asarray(ours), np.asarray(theirs)


def ratio_gap(
    rows: list[dict], method: str, n: int, baseline: str = BASELINE, resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float, int]:
    """(physics ratio - grid ratio) of mean times to the baseline, on the (map, run)s where all four
    episodes completed, with a paired 95 % bootstrap interval; and the number of pairs."""
    phys, grid = _by_task(rows, "physics"), _by_task(rows, "grid")
    quads = []
    for (m, team, map_id, run), r in phys.items():
        k, kb = (m, team, map_id, run), (baseline, team, map_id, run)
        if m != method or team != n or kb not in phys or k not in grid or kb not in grid:
            continue
        four = (r, phys[kb], grid[k], grid[kb])
        if all(x["outcome"] == "completed" for x in four) and float(four[1]["time_s"]) > 0 \
                and float(four[3]["time_s"]) > 0:
            quads.append([float(x["time_s"]) for x in four])
    if not quads:
        return math.nan, math.nan, math.nan, 0
    q = np.asarray(quads)

    def gap(a):
        return a[..., 0].mean(-1) / a[..., 1].mean(-1) - a[..., 2].mean(-1) / a[..., 3].mean(-1)

    idx = np.random.default_rng(seed).integers(0, len(q), (resamples, len(q)))
    lo, hi = np.percentile(gap(q[idx]), [2.5, 97.5])
    return float(gap(q)), float(lo), float(hi), len(q)


def _cell(values, digits=1) -> str:
    m, half, n = mean_ci(values)
    if n == 0:
        return "–"
    return f"{m:.{digits}f}" if math.isnan(half) else f"{m:.{digits}f} ± {half:.{digits}f}"


def _ratio(rows, method, n, engine, baseline) -> str:
    ours, theirs = paired(rows, method, n, "time_s", engine, baseline)
    point, lo, hi = ratio_of_means(ours, theirs)
    return "–" if math.isnan(point) else f"{point:.2f} [{lo:.2f}, {hi:.2f}]"


def table3_markdown(rows: list[dict], baseline: str = BASELINE) -> str:
    methods = list(dict.fromkeys(r["method"] for r in rows))
    teams = sorted({int(r["team_size"]) for r in rows})
    lines = [
        "| robots | method | time (s) | distance (m) | coverage (%) | wall / robot collisions | stuck "
        "| completed "
        f"| time / {baseline} (physics) | same in the grid world | gap | paper time, distance |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in teams:
        for method in methods:
            here = [
                r
                for r in rows
                if r["method"] == method and int(r["team_size"]) == n and r["engine"] == "physics"
            ]
            if not here:
                continue
            done = [r for r in here if r["outcome"] == "completed"]
            outcomes = {
                o: sum(r["outcome"] == o for r in here) for o in ("completed", "exhausted", "truncated")
            }
            gap, lo, hi, pairs = (
                ratio_gap(rows, method, n, baseline) if method != baseline else (math.nan,) * 4
            )
            paper = PAPER_TABLE3.get(n, {}).get(method)  # classical rows only: never beside a network
            lines.append(
                f"| {n} | {method} | {_cell([float(r['time_s']) for r in done])} "
                f"| {_cell([float(r['distance_m']) for r in done])} "
                f"| {_cell([100 * float(r['coverage']) for r in here])} "
                f"| {_cell([float(r['wall_collisions']) for r in here])} / "
                f"{_cell([float(r['robot_collisions']) for r in here])} "
                f"| {_cell([float(r['stuck_events']) for r in here])} "
                f"| {outcomes['completed']}/{len(here)}"
                + (
                    f" ({outcomes['exhausted']} exhausted, {outcomes['truncated']} truncated)"
                    if outcomes["completed"] < len(here)
                    else ""
                )
                + f" | {_ratio(rows, method, n, 'physics', baseline) if method != baseline else '1'} "
                f"| {_ratio(rows, method, n, 'grid', baseline) if method != baseline else '1'} "
                f"| {'–' if math.isnan(gap) else f'{gap:+.3f} [{lo:+.3f}, {hi:+.3f}] ({pairs})'} "
                f"| {'–' if paper is None else f'{paper[0]}, {paper[1]}'} |"
            )
        ran_ours = any(m.split(":", 1)[0] == "tbde_net" for m in methods)
        if ran_ours and PAPER_TBDE_NET in PAPER_TABLE3.get(n, {}):
            t_p, d_p = PAPER_TABLE3[n][PAPER_TBDE_NET]
            lines.append(f"| {n} | {PAPER_TBDE_NET} | – | – | – | – | – | – | – | – | – | {t_p}, {d_p} |")
    f = sweep_figures(rows)
    if f:
        lines += [
            "",
            f"Over all {f['episodes']} physics episodes: {100 * f['coverage_at_least_95']:.1f} % end with "
            ">= 95 % of the true reachable free space mapped; map agreement with the ground truth on the "
            f"cells a robot calls known: min {100 * f['map_agreement_min']:.2f} %, "
            f"mean {100 * f['map_agreement_mean']:.2f} %; "
            f"outcomes {f['outcomes']}; median speed {f['real_time_factor_median']}x real time per episode "
            "(wall time of one worker, the sweep's workers sharing the cores).",
        ]
    lines += [
        "",
        "Means ± 95 % confidence half-widths over episodes (time and distance: completed episodes). "
        f"Ratios: mean time over mean {baseline} time on the same maps and starts (both completed), "
        "bootstrap "
        "95 % interval; gap: the physics ratio minus the grid-world ratio on the same (map, run)s, paired "
        "bootstrap interval (pairs in brackets). Collisions: contact onsets of a robot's body with a wall / "
        "another robot; stuck: recoveries started.",
    ]
    return "\n".join(lines)


def sweep_figures(rows: list[dict]) -> dict:
    """The issue's figures over every physics episode: speed, map agreement, coverage at the end."""
    phys = [r for r in rows if r["engine"] == "physics"]
    if not phys:
        return {}
    agree = np.array([float(r["map_agreement"]) for r in phys])
    cover = np.array([float(r["coverage"]) for r in phys])
    speed = np.array([float(r["time_s"]) / max(float(r["wall_s"]), 1e-9) for r in phys])
    return {
        "episodes": len(phys),
        "real_time_factor_median": round(float(np.median(speed)), 1),
        "map_agreement_min": round(float(agree.min()), 5),
        "map_agreement_mean": round(float(agree.mean()), 5),
        "coverage_at_least_95": round(float((cover >= 0.95).mean()), 4),
        "outcomes": {
            o: int(sum(r["outcome"] == o for r in phys)) for o in ("completed", "exhausted", "truncated")
        },
    }


def figure10(sweep, method: str, map_id: str, run: int, path) -> pathlib.Path:
    """The paths of one episode per team size (re-run: episodes are deterministic): the paper's Figure 10."""
    from tbde.evaluation.sim_protocol import SimTask
    from tbde.physics.render import path_plot

    plt = pyplot()
    teams = list(sweep.team_sizes)
    fig, axes = plt.subplots(1, len(teams), figsize=(4.2 * len(teams), 4.4), squeeze=False)
    for ax, n in zip(axes[0], teams, strict=True):
        episode = sweep.physics_episode(SimTask(method, n, map_id, run))
        metrics = episode.run()
        path_plot(episode, metrics, ax)
        ax.set_title(
            f"{n} robots: {metrics.time_s:.1f} s, {metrics.distance_m:.1f} m ({metrics.outcome})", fontsize=9
        )
    fig.suptitle(f"{method} in MuJoCo, map {map_id}: paths, starts (green), goals (blue)", fontsize=10)
    return save_figure(plt, fig, path)


def episode_video(
    sweep, method: str, team_size: int, map_id: str, run: int, path, fps: int = 10, speedup: float = 4.0
) -> pathlib.Path:
    """A video of one physics episode, ``speedup`` x real time."""
    from tbde.evaluation.sim_protocol import SimTask
    from tbde.physics.render import render_frame

    episode = sweep.physics_episode(SimTask(method, team_size, map_id, run))
    recorder = FrameRecorder(speedup / fps, max_frames=400)
    episode.run(on_frame=lambda e: recorder.add(e.t, render_frame(e)), frame_every_s=speedup / fps)
    return write_video(recorder.frames(), path, fps)
