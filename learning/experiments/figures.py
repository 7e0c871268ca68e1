"""The paper's figures, regenerated from the experiments' JSON data (matplotlib, Agg backend).

Imported only when a figure is drawn, so the learning library never needs matplotlib.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import norm


def portfolio_figure(data: dict, path: Path) -> Path:
    """Return distributions N(μ_rᵀx, xᵀΣx) of the learned portfolios per γ (as the paper's
    figure), one panel per method, with the optimum dashed; and the gap-to-optimum curves."""
    methods = list(dict.fromkeys(r["method"] for r in data["results"]))
    gammas = [o["gamma"] for o in data["optimum"]]
    colors = plt.cm.viridis(np.linspace(0.0, 0.9, len(gammas)))
    fig, axes = plt.subplots(
        2, len(methods), figsize=(4.2 * len(methods), 6.5), squeeze=False, sharey="row"
    )
    grid = np.linspace(-3.0, 9.0, 600)
    for column, method in enumerate(methods):
        top, bottom = axes[0, column], axes[1, column]
        for color, optimum in zip(colors, data["optimum"], strict=True):
            gamma = optimum["gamma"]
            entry = next(
                r for r in data["results"] if r["method"] == method and r["gamma"] == gamma
            )
            mean, std = entry["mean_return"]["mean"], np.sqrt(entry["variance"]["mean"])
            top.plot(grid, norm.pdf(grid, mean, std), color=color, label=f"γ = {gamma:g}")
            top.plot(
                grid,
                norm.pdf(grid, optimum["mean_return"], np.sqrt(optimum["variance"])),
                color=color,
                ls="--",
                lw=0.8,
            )
            curve = np.asarray(entry["curve_mean"])
            gap = np.maximum((optimum["objective"] - curve) / abs(optimum["objective"]), 1e-5)
            steps = np.linspace(0, data["iterations"], gap.size)
            bottom.semilogy(steps, 100.0 * gap, color=color, label=f"γ = {gamma:g}")
        top.set_title(f"{method}: learned mean portfolio")
        top.set_xlabel("return R")
        top.set_ylabel("return density (dashed: optimum)")
        bottom.set_xlabel("iteration (1000 samples each)")
        bottom.set_ylabel("gap to optimum [%] (mean of seeds)")
        bottom.grid(True, which="both", alpha=0.3)
        top.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def exploration_figure(data: dict, path: Path) -> Path:
    """Quiver plots of the gradient fields over (μ, log σ), one panel per risk attitude."""
    panels = data["fields"]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 4.2), squeeze=False)
    for axis, (name, field) in zip(axes[0], panels.items(), strict=True):
        mu, log_sigma = np.meshgrid(field["mu"], field["log_sigma"])
        d_mu, d_log_sigma = np.asarray(field["grad_mu"]), np.asarray(field["grad_log_sigma"])
        length = np.hypot(d_mu, d_log_sigma)
        length[length == 0.0] = 1.0
        axis.contourf(
            mu, log_sigma, np.asarray(field["objective"]), levels=20, cmap="Greys_r", alpha=0.6
        )
        grows = d_log_sigma > 0.0
        axis.quiver(
            mu,
            log_sigma,
            d_mu / length,
            d_log_sigma / length,
            np.where(grows, 1.0, 0.0),
            cmap="coolwarm",
        )
        axis.set_title(f"{name} (γ = {field['gamma']:g}); red: σ grows")
        axis.set_xlabel("μ = ω₁")
        axis.set_ylabel("log σ = ω₂")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def toy_badminton_figure(data: dict, path: Path) -> Path:
    """Speed, error, landing and cost spread of the learned controls against γ (both signs)."""
    keys = (
        ("velocity", "initial speed |u| [m/s]"),
        ("error", "error e = x_des − x₁ [m]"),
        ("landing_std", "std of landing x₁ [m]"),
        ("cost_std", "std of cost |e| [m]"),
    )
    fig, axes = plt.subplots(len(keys), 2, figsize=(9.0, 9.5), sharex="col")
    for column, sign in enumerate((1.0, -1.0)):
        entries = [r for r in data["results"] if np.sign(r["gamma"]) == sign]
        entries.sort(key=lambda r: abs(r["gamma"]))
        magnitude = [abs(r["gamma"]) for r in entries]
        for row, (key, label) in enumerate(keys):
            axis = axes[row, column]
            means = [r[key]["mean"] for r in entries]
            stds = [r[key]["std"] for r in entries]
            axis.errorbar(magnitude, means, yerr=stds, marker="o", capsize=3)
            axis.set_xscale("log")
            axis.set_ylabel(label)
            axis.grid(True, alpha=0.3)
        axes[0, column].set_title("risk-averse, γ > 0" if sign > 0 else "risk-seeking, γ < 0")
        axes[-1, column].set_xlabel("|γ|")
    fig.suptitle(
        f"toy badminton, x_des = {data['x_des']:g} m, velocity noise σ = {data['velocity_noise']:g} m/s"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
