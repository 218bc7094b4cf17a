"""`tbde-eval`: sweep methods x team sizes x comm ranges x maps x runs; write the paper's table and figures.

Outputs in the run folder: results.csv (one row per episode), curves.csv (explored fraction
over time), table.md (Table 2 layout, with the paper's figures and paired ratios to each of
``baselines``), ratios.csv (every method against every baseline: the mean of per-episode ratios
and the ratio of mean values with a bootstrap interval), fig7.png and fig8.png. Running again
with the same out= resumes an interrupted sweep.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from tbde.cli.command import interrupted, owned_folder, refuse, sweep_folder, sweep_workers
from tbde.cli.configs import CONFIG_DIR
from tbde.config import need
from tbde.evaluation import Sweep, SweepError, run_sweep, write_report
from tbde.evaluation.config import EvalConfig
from tbde.evaluation.report import check_baselines
from tbde.evaluation.store import read_rows
from tbde.evaluation.sweep import CURVE_COLUMNS, RESULT_COLUMNS, map_source
from tbde.methods.config import method_params
from tbde.methods.registry import learned_method

COMMAND = "tbde-eval"


def build_sweep(cfg: EvalConfig) -> Sweep:
    maps = map_source(cfg.maps, cfg.n_maps, cfg.map_seed, cfg.map_size, cfg.map_pool)
    methods, params = list(cfg.methods), {}
    if cfg.method is not None:  # the method under study: its settings, and in the sweep
        name, values = method_params(cfg.method)
        params[name] = values
        if name not in methods:
            methods.append(name)
    if cfg.checkpoint:
        need("tbde_net" in methods, "checkpoint", f"given with tbde_net among the methods {methods} (it is "
             "tbde_net's checkpoint; checkpoints=[<label>:<path>] adds a learned policy by itself)",
             cfg.checkpoint)
        params.setdefault("tbde_net", {})["checkpoint"] = cfg.checkpoint
    for label, path in cfg.labelled_checkpoints().items():  # tbde_net:<label> (or dme_drl:), one each
        name = f"{learned_method(path)}:{label}"
        methods.append(name)
        params[name] = {"checkpoint": path}
    return Sweep(
        methods=tuple(methods),
        team_sizes=tuple(cfg.team_sizes),
        comm_ranges_m=tuple(float(c) for c in cfg.comm_ranges_m),
        maps=maps,
        runs=cfg.runs,
        world=cfg.env,
        method_params=params,
        start_seed_base=cfg.start_seed,
    )


@hydra.main(config_path=CONFIG_DIR, config_name="eval", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = None
    try:
        typed: EvalConfig = OmegaConf.to_object(cfg)
        out = sweep_folder(typed.out, "eval")
        sweep = build_sweep(typed)
        baselines = check_baselines(typed.baselines, sweep.methods)
        workers = sweep_workers(typed, sweep.maps, sweep.team_sizes)
        with owned_folder(out):
            run_sweep(sweep, out, workers=workers, progress=typed.progress, launcher=typed.launcher,
                      ray=typed.ray)
            # the report reads the files back: resumed rows (read as text) and new ones (typed) pair alike
            rows = read_rows(out / "results.csv", RESULT_COLUMNS)
            files = write_report(rows, read_rows(out / "curves.csv", CURVE_COLUMNS), out, baselines)
    except KeyboardInterrupt:
        interrupted(COMMAND, out, "run the same command again to resume the sweep")
    except (SweepError, ValueError, OSError) as err:  # OSError: a full disk, a lost mount
        refuse(COMMAND, err)
    print(f"{len(rows)} episodes in {out}: " + ", ".join(str(f) for f in [out / "results.csv", *files]))


if __name__ == "__main__":
    main()
