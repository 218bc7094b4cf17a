"""`tbde-eval`: sweep methods x team sizes x comm ranges x maps x runs; write the paper's table and figures.

Outputs in the run folder: results.csv (one row per episode), curves.csv (explored fraction
over time), table.md (Table 2 layout, with the paper's figures and paired ratios to each of
``baselines``), ratios.csv (every method against every baseline: the mean of per-episode ratios
and the ratio of mean values with a bootstrap interval), fig7.png and fig8.png. Running again
with the same out= resumes an interrupted sweep.
"""

from __future__ import annotations

import math
import pathlib
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from tbde.envs.config import WorldConfig
from tbde.evaluation import Sweep, SweepError, folder_maps, random_maps, run_sweep, write_report
from tbde.evaluation.report import check_baselines
from tbde.evaluation.sweep import CURVE_COLUMNS, read_rows

CONFIG_DIR = str(pathlib.Path(__file__).resolve().parents[1] / "configs")


def build_sweep(cfg: DictConfig) -> Sweep:
    env = OmegaConf.to_container(cfg.env, resolve=True)
    maps = (
        random_maps(int(cfg.n_maps), int(cfg.map_seed), int(cfg.map_size))
        if str(cfg.maps) == "random"
        else folder_maps(cfg.maps)
    )
    comm = tuple(math.inf if str(c).lower() in ("inf", "infinity") else float(c) for c in cfg.comm_ranges_m)
    return Sweep(
        methods=tuple(cfg.methods),
        team_sizes=tuple(int(n) for n in cfg.team_sizes),
        comm_ranges_m=comm,
        maps=maps,
        runs=int(cfg.runs),
        world=WorldConfig.from_dict(env),
        method_params=_method_params(cfg),
        start_seed_base=int(cfg.start_seed),
    )


def _method_params(cfg: DictConfig) -> dict:
    """``method_params`` plus the ``checkpoint=`` shortcut for the learned ``tbde_net`` method."""
    params = OmegaConf.to_container(cfg.method_params, resolve=True)
    if cfg.get("checkpoint"):
        learned = params.setdefault("tbde_net", {})
        learned.setdefault("checkpoint", str(cfg.checkpoint))
        if int(cfg.workers) > 1:
            learned.setdefault("threads", 1)  # one torch thread per worker process
    return params


@hydra.main(config_path=CONFIG_DIR, config_name="eval", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = pathlib.Path(cfg.out) if cfg.out else pathlib.Path(HydraConfig.get().runtime.output_dir)
    try:
        sweep = build_sweep(cfg)
        baselines = check_baselines(cfg.baselines, sweep.methods)
        rows = run_sweep(sweep, out, workers=int(cfg.workers), progress=bool(cfg.progress))
    except (SweepError, ValueError) as err:
        print(f"tbde-eval: {err}", file=sys.stderr)
        sys.exit(2)
    files = write_report(rows, read_rows(out / "curves.csv", CURVE_COLUMNS), out, baselines)
    print(f"{len(rows)} episodes in {out}: " + ", ".join(str(f) for f in [out / "results.csv", *files]))


if __name__ == "__main__":
    main()
