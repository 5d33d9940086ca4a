"""Plot a run's learning curve: ``python docs/training_curve.py RUN_DIR OUT.png [EVAL.json ...]``.

Per-episode training reward (eq. 12 summed over the T slots, stochastic policy) from
``RUN_DIR/metrics.csv`` with its 25-episode trailing mean, and the mean episode reward of each
``marl-aris evaluate --json`` result given as a horizontal line.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

WINDOW = 25
"""episodes of the trailing mean (one round of the default 25 environments)"""


def main(run_dir: str, out: str, *evaluations: str) -> None:
    with open(Path(run_dir) / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    episode = np.array([int(r["episode"]) for r in rows])
    reward = np.array([float(r["reward"]) for r in rows])
    trailing = np.convolve(reward, np.ones(WINDOW) / WINDOW, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(episode, reward, color="tab:blue", alpha=0.25, lw=0.8, label="MO-PPO, per episode")
    ax.plot(episode[WINDOW - 1 :], trailing, color="tab:blue", lw=2, label=f"MO-PPO, {WINDOW}-episode mean")
    for path, color in zip(evaluations, ("tab:green", "tab:orange", "tab:red", "tab:purple")):
        result = json.loads(Path(path).read_text())
        ax.axhline(
            result["mean_reward"],
            color=color,
            ls="--",
            label=f"{result['policy']} (evaluation, seed {result['seed']})",
        )
    ax.set_xlabel("training episode")
    ax.set_ylabel("episode reward (eq. 12 over T slots)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:])
