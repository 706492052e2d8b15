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


def seeds_label(n: int) -> str:
    """``"1 seed"``, ``"3 seeds"``: how many runs a curve or line stands for, in a legend."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _running_mean(y: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start), NaNs left out."""
    valid = np.isfinite(y)
    sums = np.concatenate([[0.0], np.cumsum(np.where(valid, y, 0.0))])
    counts = np.concatenate([[0], np.cumsum(valid)])
    hi = np.arange(1, len(y) + 1)
    lo = np.maximum(hi - window, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (sums[hi] - sums[lo]) / (counts[hi] - counts[lo])


#: The training panels: name -> (y label, [(row key, legend label)]).
TRAINING_PANELS = {
    "discriminator": ("discriminator", [("logit_spread", "logit spread, expert - policy"),
                                        ("absorbing_reward", "reward of the absorbing state")]),
    "critic": ("critic", [("q", "mean Q1 of the TD3 batches"), ("absorbing_q", "Q1 of the absorbing state")]),
}


def learning_curve_panels(evaluations: Sequence[Mapping[str, Any]],
                          training: Sequence[Mapping[str, Any]] = ()) -> list[str]:
    """Which panels :func:`plot_learning_curve` draws: ``success`` always; ``return`` unless the
    evaluation return is the success rate again (a sparse 1-on-success reward, as on the Kuka
    tasks); ``discriminator`` and ``critic`` where training rows carry their statistics."""
    panels = ["success"]
    if any(abs(r["mean_return"] - r["success_rate"]) > 1e-9 for r in evaluations):
        panels.append("return")
    for name, (_, series) in TRAINING_PANELS.items():
        if any(series[0][0] in r for r in training):
            panels.append(name)
    return panels


def plot_learning_curve(rows: Sequence[Mapping[str, Any]], path: Path, title: str,
                        x_key: str = "env_steps", training: Sequence[Mapping[str, Any]] = ()) -> None:
    """The learning curve of one run, saved as PNG: the panels of :func:`learning_curve_panels`.

    Args:
        rows: evaluation rows (``success_rate``, ``mean_return``, ``x_key``).
        training: metrics rows of any kind; those with update statistics and ``env_steps`` (the
            trainer's episode rows, the learner's checkpoint rows) give the discriminator's logit
            spread (expert minus policy mean logit: how well it tells them apart, the scale of the
            reward) with the absorbing state's reward, and the critics' mean Q with the absorbing
            state's value. Each row is drawn faint, a running mean over about 2 % of them bold.
    """
    plt = _pyplot()
    keys = {key for _, series in TRAINING_PANELS.values() for key, _ in series}
    training = [r for r in training if "env_steps" in r and not keys.isdisjoint(r)]
    panels = learning_curve_panels(rows, training)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.6), squeeze=False)
    x = [r[x_key] for r in rows]
    for ax, panel in zip(axes[0], panels):
        ax.grid(alpha=0.3)
        if panel == "success":
            ax.plot(x, [r["success_rate"] for r in rows], marker=".")
            cut = [(xi, r["success_rate"]) for xi, r in zip(x, rows) if "cut_after" in r]
            if cut:   # evaluations that gave up (eval_give_up): their success is a lower bound
                ax.plot(*zip(*cut), ls="none", marker="^", mfc="none", color="tab:blue",
                        label="gave up: at least this")
                ax.legend(fontsize=8)
            ax.set_ylim(-0.02, 1.02)
            ax.set(ylabel="evaluation success rate", xlabel=x_key.replace("_", " "))
            continue
        if panel == "return":
            ax.plot(x, [r["mean_return"] for r in rows], marker=".", color="tab:orange")
            ax.set(ylabel="evaluation return", xlabel=x_key.replace("_", " "))
            continue
        ylabel, series = TRAINING_PANELS[panel]
        steps = np.array([r["env_steps"] for r in training], float)
        window = max(1, len(training) // 50)
        for key, label in series:
            y = np.array([float(r.get(key, np.nan)) for r in training])
            if np.isfinite(y).any():
                line, = ax.plot(steps, _running_mean(y, window), label=label)
                ax.plot(steps, y, color=line.get_color(), alpha=0.2, lw=0.6)
        ax.axhline(0.0, color="grey", lw=0.8, ls="--")
        ax.set(ylabel=ylabel, xlabel="env steps (training)")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_seed_curves(curves: Mapping[str, Sequence[tuple[Sequence[float], Sequence[float]]]], path: Path,
                     title: str, ylabel: str, xlabel: str = "environment steps",
                     hline: float | None = None, log_x_above: float | None = None) -> None:
    """Paper-style plot: per label, the mean over seeds and a band of half a standard deviation.

    Args:
        curves: ``label -> [(x, y) per seed]``; seeds are interpolated onto the union of x.
        log_x_above: an x axis linear up to this value and logarithmic beyond (curves of
            methods a hundred times apart in steps on one plot); None: linear.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, seeds in curves.items():
        grid = np.unique(np.concatenate([np.asarray(x, float) for x, _ in seeds]))
        ys = np.stack([np.interp(grid, np.asarray(x, float), np.asarray(y, float)) for x, y in seeds])
        mean, half = ys.mean(axis=0), 0.5 * ys.std(axis=0)
        line, = ax.plot(grid, mean, label=f"{label} ({seeds_label(len(seeds))})")
        ax.fill_between(grid, mean - half, mean + half, color=line.get_color(), alpha=0.2)
    if hline is not None:
        ax.axhline(hline, color="grey", lw=0.8, ls="--")
    if log_x_above is not None:
        ax.set_xscale("symlog", linthresh=log_x_above)
        ax.set_xlim(left=0)
    ax.set_xlabel(xlabel + ("" if log_x_above is None else f" (logarithmic above {log_x_above:g})"))
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
