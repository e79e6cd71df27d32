"""Figures of a run (the paper's set, docs/paper.md) and overlays of several runs, as PNG files.

Torques (paper figs. 5, 9); end-effector path against its reference (6); joint position and
velocity errors (7, 11); Cartesian error (8, 10); phase plane Δq̇ against Δq (12).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from nsmc.results.result import Result

FIGURES = ("torques", "path", "joint_errors", "cartesian_error", "phase_plane")


def _labels(result: Result) -> list[str]:
    names = result.meta.get("dof_names")
    return names if names else [f"joint {i + 1}" for i in range(result.tau.shape[1])]


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], **kwargs):
    """(figure, axes) like ``pyplot.subplots``, through matplotlib's object API: no pyplot
    state, no backend switched (a notebook that imports nsmc keeps showing its figures), and
    nothing to close: the figure is freed with its last reference."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _path_plane(result: Result) -> tuple[int, int]:
    """The two world axes along which the desired path moves the most."""
    spread = np.ptp(result.p_d, axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def run_figures(result: Result, folder: Path, title: str = "") -> list[Path]:
    """Write the five figures of one run into ``folder``; return their paths."""
    folder = Path(folder)
    t, labels = result.t, _labels(result)
    title = title or result.meta.get("label", "")
    out = []

    fig, ax = subplots(figsize=(7, 3.6))
    for i, name in enumerate(labels):
        ax.plot(t, result.tau[:, i], label=name)
    ax.set(xlabel="time t [s]", ylabel="joint torque τ [N m]", title=f"{title}: joint torques")
    ax.legend(fontsize=8, ncol=min(4, len(labels)))
    ax.grid(alpha=0.3)
    out.append(_save(fig, folder / "torques.png"))

    a, b = _path_plane(result)
    axis = "xyz"
    fig, ax = subplots(figsize=(5, 5))
    ax.plot(result.p_d[:, a], result.p_d[:, b], "k--", lw=1.2, label="desired path")
    ax.plot(result.p[:, a], result.p[:, b], lw=1.0, label="end effector")
    ax.plot(result.p[0, a], result.p[0, b], "o", ms=5, label="start")
    ax.set(xlabel=f"{axis[a]} [m]", ylabel=f"{axis[b]} [m]", title=f"{title}: end-effector path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    out.append(_save(fig, folder / "path.png"))

    fig, (ax1, ax2) = subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i, name in enumerate(labels):
        ax1.plot(t, result.e_q[:, i], label=name)
        ax2.plot(t, result.e_v[:, i], label=name)
    ax1.set(ylabel="position error Δq [rad]", title=f"{title}: joint errors")
    ax2.set(xlabel="time t [s]", ylabel="velocity error Δq̇ [rad/s]")
    for ax in (ax1, ax2):
        ax.legend(fontsize=8, ncol=min(4, len(labels)))
        ax.grid(alpha=0.3)
    out.append(_save(fig, folder / "joint_errors.png"))

    fig, ax = subplots(figsize=(7, 3.6))
    ax.semilogy(t, np.maximum(result.cartesian_error, 1e-12) * 1e3)
    ax.set(xlabel="time t [s]", ylabel="Cartesian error ‖p − p_d‖ [mm]", title=f"{title}: Cartesian error")
    ax.grid(alpha=0.3, which="both")
    out.append(_save(fig, folder / "cartesian_error.png"))

    fig, ax = subplots(figsize=(5, 5))
    for i, name in enumerate(labels):
        ax.plot(result.e_q[:, i], result.e_v[:, i], lw=0.8, label=name)
    ax.set(xlabel="position error Δq [rad]", ylabel="velocity error Δq̇ [rad/s]", title=f"{title}: phase plane")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    out.append(_save(fig, folder / "phase_plane.png"))
    return out


def overlay_figures(results: Sequence[Result], folder: Path) -> list[Path]:
    """Cartesian error and torques of several runs on shared axes."""
    folder = Path(folder)
    fig, ax = subplots(figsize=(7, 3.8))
    for r in results:
        ax.semilogy(r.t, np.maximum(r.cartesian_error, 1e-12) * 1e3, lw=1.0, label=r.meta.get("label", "?"))
    ax.set(xlabel="time t [s]", ylabel="Cartesian error ‖p − p_d‖ [mm]", title="Cartesian error, all controllers")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    paths = [_save(fig, folder / "overlay_cartesian_error.png")]

    n = results[0].tau.shape[1]
    fig, axes = subplots(n, 1, figsize=(7, 1.9 * n + 0.8), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        for r in results:
            ax.plot(r.t, r.tau[:, i], lw=0.9, label=r.meta.get("label", "?"))
        ax.set_ylabel(f"τ{i + 1} [N m]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_title("joint torques, all controllers")
    axes[0, 0].legend(fontsize=8, ncol=min(4, len(results)))
    axes[-1, 0].set_xlabel("time t [s]")
    paths.append(_save(fig, folder / "overlay_torques.png"))
    return paths
