"""`tbde-sim`: the Table 3 protocol in MuJoCo (paper section 6.2); methods x team sizes x maps x runs.

Outputs in the run folder: results.csv (one physics and one grid-world row per episode, same maps and starts),
table3.md (time, distance, coverage, collisions, stuck events with intervals; each method's time ratio to the
baseline in physics and in the grid world, and their gap), fig10.png (paths per team size) and episode.gif.
Running again with the same out= resumes an interrupted sweep.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from tbde.cli.command import interrupted, owned_folder, refuse, sweep_folder, sweep_workers
from tbde.cli.configs import CONFIG_DIR
from tbde.config import need
from tbde.evaluation.sim_protocol import COLUMNS, SimSweep, run_sim_sweep
from tbde.evaluation.sim_report import episode_video, figure10, table3_markdown
from tbde.evaluation.sim_run_config import SimRunConfig
from tbde.evaluation.store import read_rows, write_text
from tbde.evaluation.sweep import SweepError, map_source
from tbde.evaluation.video import check_video_path

COMMAND = "tbde-sim"


def build_sweep(cfg: SimRunConfig) -> SimSweep:
    maps = map_source(cfg.maps, cfg.n_maps, cfg.map_seed, pool=cfg.map_pool)
    need(not cfg.checkpoint or "tbde_net" in cfg.methods, "checkpoint",
         f"given with tbde_net among the methods {list(cfg.methods)} (it is tbde_net's checkpoint)",
         cfg.checkpoint)
    params = {"tbde_net": {"checkpoint": cfg.checkpoint}} if cfg.checkpoint else {}
    return SimSweep(
        methods=tuple(cfg.methods),
        team_sizes=tuple(cfg.team_sizes),
        maps=maps,
        runs=cfg.runs,
        sim=cfg.sim,
        method_params=params,
        start_seed_base=cfg.start_seed,
    )


@hydra.main(config_path=CONFIG_DIR, config_name="sim", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = None
    try:
        typed: SimRunConfig = OmegaConf.to_object(cfg)
        out = sweep_folder(typed.out, "sim")
        if typed.video:
            check_video_path(out / typed.video)
        sweep = build_sweep(typed)
        workers = sweep_workers(typed, sweep.maps, sweep.team_sizes)
        with owned_folder(out):
            run_sim_sweep(sweep, out, workers=workers, progress=typed.progress, launcher=typed.launcher,
                          ray=typed.ray)
            rows = read_rows(out / "results.csv", COLUMNS)
            write_text(out / "table3.md", table3_markdown(rows, typed.baseline) + "\n")
            files = [out / "results.csv", out / "table3.md"]
            first = sweep.maps.ids[0]
            if typed.figure:
                files.append(figure10(sweep, typed.video_method, first, 0, out / "fig10.png"))
            if typed.video:
                files.append(episode_video(sweep, typed.video_method, typed.video_team_size, first, 0,
                                           out / typed.video))
    except KeyboardInterrupt:
        interrupted(COMMAND, out, "run the same command again to resume the sweep")
    except (SweepError, ValueError, OSError) as err:  # OSError: a full disk, a lost mount
        refuse(COMMAND, err)
    print(f"{len(rows)} rows in {out}: " + ", ".join(str(f) for f in files))


if __name__ == "__main__":
    main()
