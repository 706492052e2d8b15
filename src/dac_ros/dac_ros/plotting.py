"""Learning-curve plots (matplotlib, headless): one run, or several seeds as mean and half a std."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curve(rows: Sequence[Mapping[str, Any]], path: Path, title: str,
                        x_key: str = "env_steps") -> None:
    """Success rate and mean return of evaluation ``rows`` against ``x_key``, saved as PNG."""
    plt = _pyplot()
    x = [r[x_key] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    ax1.plot(x, [r["success_rate"] for r in rows], marker=".")
    ax1.set_ylim(-0.02, 1.02)
    ax1.set_ylabel("evaluation success rate")
    ax2.plot(x, [r["mean_return"] for r in rows], marker=".", color="tab:orange")
    ax2.set_ylabel("evaluation return")
    for ax in (ax1, ax2):
        ax.set_xlabel(x_key.replace("_", " "))
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_seed_curves(curves: Mapping[str, Sequence[tuple[Sequence[float], Sequence[float]]]], path: Path,
                     title: str, ylabel: str, xlabel: str = "environment steps",
                     hline: float | None = None) -> None:
    """Paper-style plot: per label, the mean over seeds and a band of half a standard deviation.

    Args:
        curves: ``label -> [(x, y) per seed]``; seeds are interpolated onto the union of x.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, seeds in curves.items():
        grid = np.unique(np.concatenate([np.asarray(x, float) for x, _ in seeds]))
        ys = np.stack([np.interp(grid, np.asarray(x, float), np.asarray(y, float)) for x, y in seeds])
        mean, half = ys.mean(axis=0), 0.5 * ys.std(axis=0)
        line, = ax.plot(grid, mean, label=f"{label} ({len(seeds)} seeds)")
        ax.fill_between(grid, mean - half, mean + half, color=line.get_color(), alpha=0.2)
    if hline is not None:
        ax.axhline(hline, color="grey", lw=0.8, ls="--")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
