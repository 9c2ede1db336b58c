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


def _component_names(eta: int) -> list[str]:
    """The basis products phi (14) in the kernel's order for the built-in error vectors: integrator (x, y) ->
    x^2, xy, y^2 (eta 3); unicycle (x, y, c, s) -> z~_a z~_b, a <= b (eta 10); none for other sizes."""
    z = {3: ["x", "y"], 10: ["x", "y", "c", "s"]}.get(eta)
    return [a + b if a != b else a + "²" for k, a in enumerate(z) for b in z[k:]] if z else []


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
    ax.set_ylabel(
        r"max formation error $\max_i\|\tilde z_i\|$ [m]"
        if not run.robot.heading
        else r"max state error $\max_i\|\tilde z_i\|$"
    )
    ax.set_title(_title(run, "Formation error"), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "fig_error.png")

    # (2) min inter-robot distance with r and R (Figs 2 / 6), the whole run and a zoom on the closest approach
    d = np.asarray(run.min_distance, dtype=float)
    ok = np.isfinite(d)
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.8), gridspec_kw={"width_ratios": [3, 2]})
    phys = run.summary.get("min_distance")  # over every physics step and pair (the audit; summary.json)
    k = int(np.argmin(np.where(ok, d, np.inf))) if ok.any() else None
    span = (float(t[0]), float(t[-1]))
    for ax, zoom in zip(axes, (False, True)):
        ax.plot(t[ok], d[ok], color="k", lw=1.4, label=r"$\min_{i\neq j}\|p_i-p_j\|$ at the logged samples")
        ax.axhline(run.r, color="tab:red", ls="--", lw=1.2, label=f"safety distance r = {run.r:g} m")
        ax.axhline(run.R, color="tab:blue", ls="-.", lw=1.2, label=f"detection radius R = {run.R:g} m")
        if phys is not None:
            ax.axhline(
                phys,
                color="tab:green",
                ls=":",
                lw=1.4,
                label=f"minimum over every physics step {phys:.4f} m (summary.json)",
            )
        if k is not None:
            ax.plot(
                t[k],
                d[k],
                "o",
                color="tab:red" if d[k] <= run.r else "k",
                ms=4,
                label=f"logged minimum {d[k]:.4f} m at t = {t[k]:.2f} s",
            )
        if run.goal_regions and not ok.all():  # fewer than two robots left in the scene: no pair to measure
            ax.fill_between(
                t,
                0,
                1,
                where=~ok,
                transform=ax.get_xaxis_transform(),
                color="0.9",
                lw=0,
                label="fewer than two robots in the scene",
            )
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time t [s]")
        if zoom and k is not None:  # around the closest approach: from the start to twice its time
            hi = min(span[1], max(2.0 * (t[k] - span[0]), 0.1 * (span[1] - span[0]))) + span[0]
            ax.set_xlim(span[0], hi)
            inside = ok & (t <= hi)
            ax.set_ylim(0, 1.1 * max(float(np.max(d[inside])) if inside.any() else run.R, run.R))
            ax.set_title(f"closest approach (first {hi - span[0]:.2g} s)", fontsize=9)
        else:
            ax.set_xlim(*span)
            ax.set_ylabel("minimum distance between robots [m]")
            ax.set_title(
                _title(run, "Closest pair of robots" + (" (active robots)" if run.goal_regions else "")), fontsize=10
            )
    axes[1].legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    save(fig, "fig_min_distance.png")

    # (3) trajectories (Figs 3 / 7)
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    P = run.positions
    from ..core.obstacles import polygon
    from ..scenarios import episode_obstacles

    obstacles = episode_obstacles(run.cfg)
    for o in obstacles:  # static obstacles, as the scene has them (discs drawn round)
        if o.kind == "disc":
            ax.add_patch(plt.Circle(o.centre, o.radius, fc="0.55", ec="0.3", lw=0.8, zorder=1))
        else:
            ax.add_patch(plt.Polygon(polygon(o), closed=True, fc="0.55", ec="0.3", lw=0.8, zorder=1))
    for i in range(run.n):
        act = run.active[:, i]
        last = int(np.flatnonzero(act)[-1]) + 1 if act.any() else 1
        last = min(last + 1, len(t))  # include the sample where it arrived
        ax.plot(P[:last, i, 0], P[:last, i, 1], color=colors[i], lw=1.2)
        if run.goal_regions:
            ax.add_patch(plt.Circle(run.goals[i], run.cfg.goal_radius, color=colors[i], alpha=0.12, lw=0))
            ax.add_patch(plt.Circle(run.goals[i], run.cfg.goal_radius, fill=False, ec=colors[i], lw=0.8, ls="--"))
    ax.scatter(P[0, :, 0], P[0, :, 1], s=28, c=colors, marker="o", edgecolors="k", linewidths=0.6, zorder=3)
    ax.scatter(run.goals[:, 0], run.goals[:, 1], s=60, c=colors, marker="*", edgecolors="k", linewidths=0.6, zorder=3)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Line2D([], [], marker="o", ls="", mfc="w", mec="k", label="start"),
        Line2D([], [], marker="*", ms=10, ls="", mfc="w", mec="k", label="goal"),
        Line2D([], [], color="0.3", lw=1.2, label="path"),
    ]
    if run.goal_regions:
        handles.append(Patch(fc="0.85", ec="0.4", ls="--", label=f"goal region (radius {run.cfg.goal_radius:g} m)"))
    if obstacles:
        handles.append(Patch(fc="0.55", ec="0.3", label="obstacle"))
    if run.n <= 20:
        handles += [Line2D([], [], color=colors[i], lw=2, label=f"robot {i}") for i in range(run.n)]
    ax.legend(handles=handles, fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(run, "Trajectories"), fontsize=10)
    ax.grid(True, alpha=0.3)
    save(fig, "fig_trajectories.png")

    # (4) critic weights (Figs 4 / 8): one small panel per component, one line per robot
    W = np.asarray(run.log["weights"], dtype=float)  # (T, N, eta)
    eta = W.shape[2]
    ncols = 3 if eta <= 3 else 5
    nrows = int(np.ceil(eta / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols + 1.6, 2.1 * nrows + 0.6), sharex=True, squeeze=False)
    names = _component_names(eta)
    for j, ax in enumerate(axes.ravel()):
        if j >= eta:
            ax.axis("off")
            continue
        for i in range(run.n):
            ax.plot(t, W[:, i, j], color=colors[i], lw=0.9, alpha=0.85)
        if run.goal_regions and np.any(np.isfinite(arrivals)):
            for i in np.flatnonzero(np.isfinite(arrivals)):
                ax.axvline(arrivals[i], color=colors[i], ls=":", lw=0.8, alpha=0.8)
        ax.set_title(
            rf"$\hat W_{{i,{j + 1}}}$ ({names[j]})" if j < len(names) else rf"$\hat W_{{i,{j + 1}}}$", fontsize=8
        )
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        if j // ncols == nrows - 1 or j + ncols >= eta:
            ax.set_xlabel("time t [s]", fontsize=8)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colors[i], lw=2, label=f"robot {i}") for i in range(min(run.n, 20))]
    if run.goal_regions:
        handles.append(Line2D([], [], color="0.3", ls=":", lw=1, label="its arrival"))
    fig.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 0.95), frameon=False)
    fig.suptitle(_title(run, f"Critic weights: {eta} components (panels), one line per robot (colour)"), fontsize=10)
    fig.tight_layout()
    save(fig, "fig_weights.png")
