# wandb offline (no network needed; `wandb sync <run>/wandb/offline-run-*` uploads later) + CSV.
backend: wandb
mode: offline
project: tbde
