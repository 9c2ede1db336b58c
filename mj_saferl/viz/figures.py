"""The paper's figures for one recorded run, as PNGs (matplotlib, Agg: no display needed).

fig_error.png          max_i ||z~_i|| over time, log scale            (paper Figs 1 / 5)
fig_min_distance.png   minimum inter-robot distance with r and R      (Figs 2 / 6)
fig_trajectories.png   paths, starts, goals (and goal regions)        (Figs 3 / 7)
fig_weights.png        every robot's critic weights over time         (Figs 4 / 8)

Robot colours are :func:`mj_saferl.render.robot_colors`, the same as in the video.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..artefacts import WriteError, partial_name, png_problem
from .render import _Run, robot_colors

__all__ = ["write_figures", "FIGURE_FILES"]

FIGURE_FILES = ("fig_error.png", "fig_min_distance.png", "fig_trajectories.png", "fig_weights.png")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _title(run: _Run, what: str) -> str:
    c = run.cfg
    return f"{what}\n{c.dynamics}, {run.n} robots, seed {c.seed}"


def _arrivals(run: _Run) -> np.ndarray:
    a = run.summary.get("arrival_times") or []
    return np.array([np.nan if v is None else float(v) for v in a]) if a else np.full(run.n, np.nan)


def write_figures(run_dir, out_dir=None, dpi: int = 130) -> list[Path]:
    """Write the four figures of the run in ``run_dir`` (into ``out_dir``, default run_dir); return their paths.

    run_dir: a directory written by run_episode (or an EpisodeResult, then out_dir is required unless
    it has ``out``).
    """
    run = _Run(run_dir)
    if out_dir is None:
        if isinstance(run_dir, (str, Path)):
            out_dir = Path(run_dir)
        elif getattr(run_dir, "out", None) is not None:
            out_dir = Path(run_dir.out)
        else:
            raise ValueError("out_dir: got None for an in-memory result, expected a directory to write into")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    colors = robot_colors(run.n)
    t = run.time
    arrivals = _arrivals(run) if run.goal_regions else None
    written: list[Path] = []
    parts: list[Path] = []

    def save(fig, name):
        # each figure under a temporary name; all four are renamed at the end (never 1 of 4 after a Ctrl-C)
        p = out_dir / name
        tmp = partial_name(p)
        parts.append(tmp)
        try:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
        except OSError as exc:
            raise WriteError(f"cannot write {p}: {exc.strerror or exc}") from None
        finally:
            plt.close(fig)
        problem = png_problem(tmp)
        if problem:
            raise WriteError(f"cannot write {p}: {problem}")
        written.append(p)

    try:
        _draw(run, plt, colors, t, arrivals, save)
        for tmp, p in zip(parts, written):
            os.replace(tmp, p)
    finally:
        for tmp in parts:
            tmp.unlink(missing_ok=True)
    return written


def _draw(run, plt, colors, t, arrivals, save) -> None:
    """The four figures, each handed to save(fig, name)."""

    # (1) max formation error, log y (Figs 1 / 5)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    e = np.asarray(run.log["max_error"], dtype=float)
    pos = e > 0
    ax.semilogy(t[pos], e[pos], color="k", lw=1.4, label=r"$\max_i \|\tilde z_i\|$ over active robots")
    if run.goal_regions and np.any(np.isfinite(arrivals)):
        for a in arrivals[np.isfinite(arrivals)]:
            ax.axvline(a, color="0.6", ls=":", lw=0.8)
        ax.plot([], [], color="0.6", ls=":", lw=0.8, label="a robot arrives (leaves the scene)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"max formation error $\max_i\|\tilde z_i\|$ [m]" if not run.robot.heading
                  else r"max state error $\max_i\|\tilde z_i\|$")
    ax.set_title(_title(run, "Formation error"), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "fig_error.png")

    # (2) min inter-robot distance with r and R (Figs 2 / 6)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    d = np.asarray(run.min_distance, dtype=float)
    ok = np.isfinite(d)
    ax.plot(t[ok], d[ok], color="k", lw=1.4, label=r"$\min_{i\neq j}\|p_i-p_j\|$")
    ax.axhline(run.r, color="tab:red", ls="--", lw=1.2, label=f"safety distance r = {run.r:g} m")
    ax.axhline(run.R, color="tab:blue", ls="-.", lw=1.2, label=f"detection radius R = {run.R:g} m")
    dmin = float(np.min(d[ok])) if ok.any() else float("nan")
    if ok.any():
        k = int(np.argmin(np.where(ok, d, np.inf)))
        ax.plot(t[k], d[k], "o", color="tab:red" if d[k] <= run.r else "k", ms=4,
                label=f"minimum {dmin:.3f} m at t = {t[k]:.2f} s")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("minimum distance between robots [m]")
    ax.set_title(_title(run, "Closest pair of robots" + (" (active robots)" if run.goal_regions else "")), fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    save(fig, "fig_min_distance.png")

    # (3) trajectories (Figs 3 / 7)
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    P = run.positions
    for i in range(run.n):
        act = run.active[:, i]
        last = int(np.flatnonzero(act)[-1]) + 1 if act.any() else 1
        last = min(last + 1, len(t))  # include the sample where it arrived
        ax.plot(P[:last, i, 0], P[:last, i, 1], color=colors[i], lw=1.2)
        if run.goal_regions:
            ax.add_patch(plt.Circle(run.goals[i], run.cfg.goal_radius, color=colors[i], alpha=0.12, lw=0))
            ax.add_patch(plt.Circle(run.goals[i], run.cfg.goal_radius, fill=False, ec=colors[i], lw=0.8, ls="--"))
    ax.scatter(P[0, :, 0], P[0, :, 1], s=28, c=colors, marker="o", edgecolors="k", linewidths=0.6, zorder=3)
    ax.scatter(run.goals[:, 0], run.goals[:, 1], s=60, c=colors, marker="*", edgecolors="k", linewidths=0.6,
               zorder=3)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], marker="o", ls="", mfc="w", mec="k", label="start"),
               Line2D([], [], marker="*", ms=10, ls="", mfc="w", mec="k", label="goal"),
               Line2D([], [], color="0.3", lw=1.2, label="path")]
    if run.goal_regions:
        handles.append(Patch(fc="0.85", ec="0.4", ls="--", label=f"goal region (radius {run.cfg.goal_radius:g} m)"))
    if run.n <= 20:
        handles += [Line2D([], [], color=colors[i], lw=2, label=f"robot {i}") for i in range(run.n)]
    ax.legend(handles=handles, fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(run, "Trajectories"), fontsize=10)
    ax.grid(True, alpha=0.3)
    save(fig, "fig_trajectories.png")

    # (4) critic weights (Figs 4 / 8)
    W = np.asarray(run.log["weights"], dtype=float)        # (T, N, eta)
    eta = W.shape[2]
    styles = ["-", "--", ":", "-."] if eta <= 4 else ["-"]
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    for i in range(run.n):
        for j in range(eta):
            ax.plot(t, W[:, i, j], color=colors[i], lw=0.9, ls=styles[j % len(styles)], alpha=0.85)
    if run.goal_regions and np.any(np.isfinite(arrivals)):
        for i in np.flatnonzero(np.isfinite(arrivals)):
            ax.axvline(arrivals[i], color=colors[i], ls="--", lw=1.2, alpha=0.9)
    from matplotlib.lines import Line2D

    handles = []
    if len(styles) > 1:
        handles += [Line2D([], [], color="0.3", ls=styles[j], label=rf"component $\hat W_{{i,{j + 1}}}$")
                    for j in range(eta)]
    if run.goal_regions:
        handles.append(Line2D([], [], color="0.3", ls="--", lw=1.2, label="arrival time of robot i\n(vertical, its colour)"))
    if run.n <= 20:
        handles += [Line2D([], [], color=colors[i], lw=2, label=f"robot {i}") for i in range(run.n)]
    ax.legend(handles=handles, fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"critic weights $\hat W_i$ (dimensionless)")
    what = "line style = component" if len(styles) > 1 else "one line per component"
    ax.set_title(_title(run, f"Critic weights, {eta} per robot (colour = robot, {what})"), fontsize=10)
    ax.grid(True, alpha=0.3)
    save(fig, "fig_weights.png")
