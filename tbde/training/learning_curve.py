"""learning_curve.png of a run folder: training return and time, the greedy policy against the baselines."""

from __future__ import annotations

import pathlib

import numpy as np

from tbde.training.run_log import read_csv


def plot_learning_curve(out: pathlib.Path) -> pathlib.Path | None:
    """learning_curve.png: episode return and exploration time (moving averages), greedy eval vs NF."""
    train = read_csv(out / "train.csv") if (out / "train.csv").exists() else []
    if not train:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = read_csv(out / "eval.csv") if (out / "eval.csv").exists() else []
    ep = np.array([float(r["episode"]) for r in train])
    k = max(1, min(50, len(train) // 10))

    def smooth(x):
        x = np.asarray(x, dtype=float)
        return np.convolve(x, np.ones(k) / k, mode="valid") if len(x) >= k else x

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(ep[k - 1 :] if len(ep) >= k else ep, smooth([float(r["return"]) for r in train]))
    axes[0].set(xlabel="episode", ylabel=f"team return (mean of {k})", title="Training reward")
    axes[1].plot(
        ep[k - 1 :] if len(ep) >= k else ep,
        smooth([float(r["time_s"]) for r in train]),
        label=f"training episodes (sampled actions, mean of {k})",
        alpha=0.7,
    )
    if ev:
        e = [float(r["episode"]) for r in ev]
        axes[1].plot(e, [float(r["time_s"]) for r in ev], "o-", label="greedy policy, held-out maps")
        axes[1].plot(e, [float(r["nf_time_s"]) for r in ev], "k--", label="nearest frontier, held-out maps")
        if ev[0].get("rf_time_s"):
            axes[1].plot(
                e,
                [float(r["rf_time_s"]) for r in ev],
                ":",
                color="grey",
                label="random frontier, held-out maps",
            )
    axes[1].set(xlabel="episode", ylabel="exploration time (s)", title="Exploration time")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
