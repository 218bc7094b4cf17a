"""The run's logs: train.csv and eval.csv in the run folder, and wandb (offline by default) beside them."""

from __future__ import annotations

import csv
import dataclasses
import pathlib

TRAIN_COLUMNS = [
    "episode", "frames", "updates", "wall_s", "return", "time_s", "distance_m", "coverage", "decisions",
    "completed", "loss_actor", "loss_value", "q_mean",
]
EVAL_COLUMNS = [
    "episode", "updates", "wall_s", "time_s", "nf_time_s", "rf_time_s", "time_ratio", "distance_m",
    "coverage", "completed",
]


def read_csv(path: pathlib.Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_csv(path: pathlib.Path, columns: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)


class RunLog:
    """Appends rows to train.csv / eval.csv (and logs them to wandb when ``logger.backend=wandb``).

    ``resume_episode``: a resumed run into the same folder drops the rows past its checkpoint
    (they are redone), so no row is repeated.
    """

    def __init__(self, out: pathlib.Path, logger, run_config, resume_episode: int | None):
        self.out = out
        self.files = {"train": out / "train.csv", "eval": out / "eval.csv"}
        self.columns = {"train": TRAIN_COLUMNS, "eval": EVAL_COLUMNS}
        for kind, path in self.files.items():
            if resume_episode is not None and path.exists():
                keep = [r for r in read_csv(path) if int(float(r["episode"])) <= resume_episode]
                write_csv(path, self.columns[kind], keep)
            elif not path.exists():
                write_csv(path, self.columns[kind], [])
        self.wandb = None
        if logger.backend == "wandb":
            import wandb

            self.wandb = wandb.init(
                project=str(logger.project),
                mode=str(logger.mode),
                dir=str(out),
                config=dataclasses.asdict(run_config),
                reinit="finish_previous",
            )

    def write(self, kind: str, row: dict) -> None:
        with open(self.files[kind], "a", newline="") as f:
            csv.DictWriter(f, self.columns[kind]).writerow({k: row.get(k, "") for k in self.columns[kind]})
        if self.wandb is not None:
            self.wandb.log(
                {f"{kind}/{k}": v for k, v in row.items() if k != "episode" and v != ""},
                step=int(row["episode"]),
            )

    def close(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()
