"""The thesis' figure set of a servo run [V Figs. 4.2–4.13], and the run's output folder."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..util.jsonio import write_json

if TYPE_CHECKING:  # pragma: no cover
    from .plant import ServoRun

__all__ = ["plot_figures", "write_outputs"]


def plot_figures(result: "ServoRun", outdir: str | Path, *, dpi: int = 80) -> list[Path]:
    """The thesis' figure set [V Figs. 4.2–4.13] as PNGs in ``outdir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    title = f"test {cfg.test}, {result.summary['sampling']}, {cfg.output}, {cfg.measurement}"
    yg = np.asarray(cfg.y_goal, dtype=float)
    paths = []
    for name, draw in (("image_coordinates.png", _image_coordinates), ("voltages.png", _voltages),
                       ("errors.png", _errors), ("screens.png", _screens), ("paths_3d.png", _paths_3d),
                       ("cartesian.png", _cartesian)):
        fig = draw(plt, result.log, yg, title, cfg.resolution)
        fig.savefig(out / name, dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        paths.append(out / name)
    return paths


def _image_coordinates(plt, L, yg, title, resolution):
    """[V Figs. 4.2–4.4]: y, y_d and ŷ per coordinate against time, the goal as a grey line."""
    t = L["t"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, L["y"][:, i], "r", label="real")
        ax.plot(t, L["y_d"][:, i], "k", label="desired")
        ax.plot(t, L["y_hat"][:, i], "b--", label="estimated")
        ax.axhline(yg[i], color="0.6", lw=0.8)
        ax.set_ylabel(f"y{i + 1} (px)")
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t (s)")
    return fig


def _voltages(plt, L, yg, title, resolution):
    """The control signal: each joint's voltage against time."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i in range(3):
        ax.plot(L["t"], L["v"][:, i], label=f"joint {i + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("v (V)")
    ax.legend(fontsize=8)
    ax.set_title(f"control signal, {title}")
    return fig


def _errors(plt, L, yg, title, resolution):
    """‖ỹ‖ to the goal and ‖y − y_d‖ to the reference against time."""
    t = L["t"]
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axes[0].plot(t, np.linalg.norm(L["y"] - yg, axis=1))
    axes[0].set_ylabel("‖ỹ‖ (px)")
    axes[1].plot(t, np.linalg.norm(L["y"] - L["y_d"], axis=1))
    axes[1].set_ylabel("‖Δy‖ (px)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(title)
    return fig


def _screens(plt, L, yg, title, resolution):
    """The marker's path on each camera's screen (image axes as the camera sees them)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    W, H = resolution
    axes[0].plot(L["y"][:, 0], L["y"][:, 1], "r", label="y")
    axes[0].plot(L["y_d"][:, 0], L["y_d"][:, 1], "k--", label="y_d")
    axes[0].plot(*yg[:2], "bo")
    axes[0].plot(L["y"][0, 0], L["y"][0, 1], "bo")
    axes[0].set(xlim=(0, W), ylim=(H, 0), xlabel="y1 (px)", ylabel="y2 (px)", title="screen one")
    axes[1].plot(L["y1p"], L["y"][:, 2], "r")
    axes[1].plot(L["y1p"][[0, -1]], L["y"][[0, -1], 2], "bo")
    axes[1].set(xlim=(0, W), ylim=(H, 0), xlabel="y'1 (px)", ylabel="y3 (px)", title="screen two")
    axes[0].legend(fontsize=8)
    return fig


def _paths_3d(plt, L, yg, title, resolution):
    """The path in image space (y and y_d) and in Cartesian space."""
    fig = plt.figure(figsize=(10, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*L["y_d"].T, "k", label="y_d")
    ax.plot(*L["y"].T, "r", label="y")
    ax.set(xlabel="y1", ylabel="y2", zlabel="y3", title="image space")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    ax.plot(*L["x"].T, "b")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="Cartesian path")
    return fig


def _cartesian(plt, L, yg, title, resolution):
    """The end-effector's Cartesian coordinates against time."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i, n in enumerate("xyz"):
        ax.plot(L["t"], L["x"][:, i], label=n)
    ax.set(xlabel="t (s)", ylabel="m", title="end-effector Cartesian coordinates")
    ax.legend(fontsize=8)
    return fig


def write_outputs(result: "ServoRun", outdir: str | Path, *, figures: bool = True) -> Path:
    """``outdir/summary.json`` (+ figures, + ``log.npz``); returns the summary path."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    p = write_json(out / "summary.json", result.summary, indent=2)
    np.savez_compressed(out / "log.npz", **result.log)
    if figures and len(result.log["t"]) > 1:
        plot_figures(result, out)
    return p
