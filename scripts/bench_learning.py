"""Does the critic learn the optimum? The paper's learning law (23) against Bellman-error extrapolation.

    .venv/bin/python scripts/bench_learning.py                 # everything; writes docs/learning.md + figures
    .venv/bin/python scripts/bench_learning.py --seeds 5 --no-doc

Every number is measured on MuJoCo episodes (``mj_saferl.experiments.episode.run_episode``), no speed limit
(the unconstrained problem, where the integrator's W* = [1, 0, 1] is known in closed form):

1. integrator, one robot, no neighbours, W^(0) = 0, 20 s, 16 fixed starts: ||W^ - W*||_inf at the end (and the
   first time it stays <= 0.01), and the frozen learned policy's worst-direction J/J* = max (1 + lam^2)/(2 lam)
   over the eigenvalues lam of P (metrics.frozen_policy_ratio);
2. integrator, ten robots, default scenario, seeds 0..S-1: every robot's final ||W^ - W*||_inf, collision-free,
   all reached, J_i / V*_i (median, IQR);
3. unicycle, ten robots, default scenario, seeds 0..S-1: J_i / J_opt,i per robot (median, IQR, worst) for both
   laws and the fixed identity weights (method potential-optimal), J_opt from the numerical optimum of the
   robot's own problem (mj_saferl.experiments.optimal; cached in --cache, the solves are the slow part);
4. the paper's alpha = 0.001 with the extrapolated law (integrator, one robot and ten robots).

Plots of ||W^ - W*||_inf over time for both laws go to docs/figures/learning_*.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mj_saferl.config import PAPER_CONTROLLER, resolve
from mj_saferl.core.basis import QuadraticBasis
from mj_saferl.experiments import metrics
from mj_saferl.experiments.episode import run_episode
from mj_saferl.experiments.optimal import unicycle_optimal_cost
from mj_saferl.core.potential import PotentialUndefined
from mj_saferl.safety.audit import NonFiniteError
from mj_saferl.scenarios import make_episode

ROOT = Path(__file__).resolve().parent.parent
W_STAR = QuadraticBasis(2).identity_weights()  # [1, 0, 1]
LAWS = ("paper", "extrapolated")
# 16 starts, metres from the goal (0, 0): axis-aligned, diagonal, small (~1 m) and large (~10 m)
STARTS = [
    (6, 0),
    (-1, 0.5),
    (10, 0),
    (0, -10),
    (0, 3),
    (-4, 0),
    (7.07, 7.07),
    (-7, 7),
    (3, -8),
    (-9.5, 2),
    (0.3, 0.2),
    (-0.5, -0.8),
    (2, 1),
    (-2.5, -6),
    (5, -5),
    (8, 3),
]
TOL = 0.01
CRITIC = PAPER_CONTROLLER  # the critic's learning laws, unbounded (the default is the bounded critic-sat)


def q(x, p):
    return float(np.percentile(x, p))


def first_time_below(t, err, tol):
    """First sample time after which err stays <= tol (NaN if it does not end there)."""
    bad = np.flatnonzero(err > tol)
    if len(bad) == 0:
        return float(t[0])
    k = bad[-1] + 1
    return float(t[k]) if k < len(t) else float("nan")


def one_robot(law: str, alpha: float | None = None, duration: float = 20.0):
    rows, curves = [], []
    for s in STARTS:
        kw = {"alpha": alpha} if alpha is not None else {}
        cfg = resolve(
            robots=1, starts=[list(map(float, s))], goals=[[0.0, 0.0]], learning=law, duration=duration, **CRITIC, **kw
        )
        r = run_episode(cfg)
        err = metrics.weight_error(r.log, W_STAR)[:, 0]
        W = r.log["weights"][-1, 0].astype(float)
        rows.append(
            {
                "start": s,
                "err": float(err[-1]),
                "t_tol": first_time_below(r.log["time"], err, TOL),
                "frozen": float(metrics.frozen_policy_ratio(W)[0]),
                "W": W.tolist(),
                "J_ratio": float(metrics.cost_ratio(r.log, cfg)[0]),
            }
        )
        curves.append((r.log["time"], err))
    return rows, curves


def ten_integrators(law: str, seeds, alpha: float | None = None):
    out = {"err": [], "collision_free": [], "reached": [], "J_ratio": [], "seed_max_err": []}
    curve = None
    for seed in seeds:
        kw = {"alpha": alpha} if alpha is not None else {}
        cfg = resolve(seed=seed, learning=law, **CRITIC, **kw)
        r = run_episode(cfg)
        e = metrics.weight_error(r.log, W_STAR)
        out["err"].extend(e[-1].tolist())
        out["seed_max_err"].append(float(e[-1].max()))
        out["collision_free"].append(bool(r.summary["collision_free"]))
        out["reached"].append(int(r.summary["reached"]))
        out["J_ratio"].extend(metrics.cost_ratio(r.log, cfg).tolist())
        if seed == seeds[0]:
            curve = (r.log["time"], e)
    return out, curve


def _key(p, th, g):
    return f"{p[0]:.6f},{p[1]:.6f},{th:.6f},{g[0]:.6f},{g[1]:.6f}"


def ten_unicycles(variant: dict, seeds, cache: dict, cache_path: Path | None):
    ratios, cf, reached, missed, diverged = [], [], [], 0, []
    for seed in seeds:
        cfg = resolve(dynamics="unicycle", seed=seed, stop_on_violation=False, **{**CRITIC, **variant})
        try:
            r = run_episode(cfg)
        except (
            NonFiniteError,
            PotentialUndefined,
        ) as exc:  # counted as not collision-free, not all reached; no J for this seed
            print(f"  {variant} seed {seed}: {exc}", flush=True)
            diverged.append(seed)
            cf.append(False)
            reached.append(0)
            continue
        ep = make_episode(cfg, 10)
        J_opt = []
        for i in range(cfg.robots):
            k = _key(ep.starts[i], float(ep.headings[i]), ep.goals[i])
            if k not in cache:
                res = unicycle_optimal_cost(
                    ep.starts[i], ep.headings[i], ep.goals[i], goal_radius=cfg.goal_radius, horizon=10.0
                )
                cache[k] = {"J": res["J"], "reached": res["reached"]}
                if cache_path is not None:
                    cache_path.write_text(json.dumps(cache))
            missed += not cache[k]["reached"]
            J_opt.append(cache[k]["J"])
        ratios.extend(metrics.optimal_cost_ratio(r.log, np.array(J_opt)).tolist())
        cf.append(bool(r.summary["collision_free"]))
        reached.append(int(r.summary["reached"]))
    return {"ratio": ratios, "collision_free": cf, "reached": reached, "opt_not_reached": missed, "diverged": diverged}


UNI_STARTS = [
    ((s[0], s[1]), h)
    for s in [(4, 0), (-3, 5), (6, 6), (0, -7), (-8, -2), (2, 2), (-1.5, 0), (5, -6)]
    for h in (0.0, 2.5)
]


def one_unicycle(variant: dict, cache: dict, cache_path: Path | None):
    """J / J_opt of one unicycle without neighbours (W^(0) = 0) from each of UNI_STARTS to the goal (0, 0)."""
    out = []
    for s, h in UNI_STARTS:
        cfg = resolve(
            dynamics="unicycle",
            robots=1,
            starts=[list(map(float, s))],
            headings=[h],
            goals=[[0.0, 0.0]],
            weight_init_std=0.0,
            **{**CRITIC, **variant},
        )
        r = run_episode(cfg)
        k = _key(s, h, (0.0, 0.0))
        if k not in cache:
            res = unicycle_optimal_cost(s, h, (0.0, 0.0), goal_radius=cfg.goal_radius, horizon=10.0)
            cache[k] = {"J": res["J"], "reached": res["reached"]}
            if cache_path is not None:
                cache_path.write_text(json.dumps(cache))
        out.append(float(metrics.optimal_cost_ratio(r.log, np.array([cache[k]["J"]]))[0]))
    return out


def identity_residual() -> float:
    from mj_saferl.core.critic import bellman_residual
    from mj_saferl.core.dynamics import UNICYCLE

    rng = np.random.default_rng(0)
    p = rng.uniform(-8, 8, (20000, 2))
    z = UNICYCLE.state(p, rng.uniform(-np.pi, np.pi, 20000))
    zt = z - np.column_stack([np.zeros_like(p), -p / np.linalg.norm(p, axis=1)[:, None]])
    W = np.tile(QuadraticBasis(4).identity_weights(), (len(p), 1))
    e = bellman_residual(QuadraticBasis(4), UNICYCLE, z, zt, W)
    return float(np.median(np.abs(e) / np.sum(zt**2, axis=1)))


def plot(curves_by_law, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves_by_law), figsize=(11, 4), sharey=True)
    for ax, (law, curves) in zip(axes, curves_by_law.items()):
        for t, e in curves:
            ax.semilogy(t, np.maximum(e, 1e-7), lw=1)
        ax.axhline(TOL, color="k", ls="--", lw=0.8)
        ax.set_title(f"learning = {law!r}")
        ax.set_xlabel("t (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("||W^_i - W*||_inf")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt(x, d=3):
    return "inf" if not np.isfinite(x) else f"{x:.{d}g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--unicycle-seeds", type=int, default=None, help="default: --seeds")
    ap.add_argument("--cache", type=Path, default=ROOT / "runs" / "learning_jopt.json")
    ap.add_argument("--no-doc", action="store_true")
    a = ap.parse_args(argv)
    seeds = list(range(a.seeds))
    useeds = list(range(a.unicycle_seeds if a.unicycle_seeds is not None else a.seeds))
    t0 = time.time()
    R = {}
    lines = []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    # 1. one integrator
    one, one_curves = {}, {}
    for law in LAWS:
        one[law], one_curves[law] = one_robot(law)
    say("## 1. Integrator, one robot, no neighbours, W^(0) = 0, 20 s, defaults")
    say("")
    say(
        "| start (m) | paper: ‖Ŵ − W*‖∞ | paper: frozen J/J* | extrapolated: ‖Ŵ − W*‖∞ | extrapolated: ≤ 0.01 from (s) "
        "| extrapolated: frozen J/J* |"
    )
    say("|---|---|---|---|---|---|")
    for p, x in zip(one["paper"], one["extrapolated"]):
        say(
            f"| ({p['start'][0]:g}, {p['start'][1]:g}) | {p['err']:.3g} | {fmt(p['frozen'], 4)} | {x['err']:.2g} | "
            f"{x['t_tol']:.2f} | {x['frozen']:.7f} |"
        )
    for law in LAWS:
        e = [r["err"] for r in one[law]]
        fr = [r["frozen"] for r in one[law]]
        say(
            f"\n- {law}: worst ‖Ŵ − W*‖∞ at 20 s = {max(e):.3g} (target ≤ 0.01), worst frozen J/J* = {fmt(max(fr), 7)} "
            f"(target ≤ 1.001); {sum(v <= TOL for v in e)}/{len(e)} starts within 0.01"
        )
    R["one"] = one

    # 2. ten integrators
    ten, ten_curves = {}, {}
    for law in LAWS:
        ten[law], ten_curves[law] = ten_integrators(law, seeds)
    say(f"\n## 2. Integrator, ten robots, default scenario, seeds 0–{seeds[-1]}, 20 s")
    say("")
    say(
        "| law | worst robot ‖Ŵ − W*‖∞ | median robot | robots ≤ 0.05 | collision-free seeds | seeds all reached "
        "| J_i/V*_i median (IQR) |"
    )
    say("|---|---|---|---|---|---|---|")
    for law in LAWS:
        t = ten[law]
        J = np.array(t["J_ratio"])
        say(
            f"| {law} | {max(t['err']):.3g} | {np.median(t['err']):.3g} | {sum(v <= 0.05 for v in t['err'])}/"
            f"{len(t['err'])} | {sum(t['collision_free'])}/{len(seeds)} | {sum(v == 10 for v in t['reached'])}/"
            f"{len(seeds)} | {np.median(J):.3f} ({q(J, 25):.3f}–{q(J, 75):.3f}) |"
        )
    R["ten_integrators"] = ten

    # 4. the paper's alpha
    say("\n## 4. The paper's α = 0.001 with the extrapolated law (integrator)")
    slow, slow_curves = one_robot("extrapolated", alpha=0.001)
    e = [r["err"] for r in slow]
    say(
        f"\n- one robot, 16 starts, 20 s: ‖Ŵ − W*‖∞ median {np.median(e):.3g}, worst {max(e):.3g} (the law's rate "
        "scales with α: α = 0.001 is 10⁴ times slower than the default 10)"
    )
    slow100, _ = one_robot("extrapolated", alpha=0.001, duration=200.0)
    e100 = [r["err"] for r in slow100]
    say(f"- one robot, 16 starts, 200 s: ‖Ŵ − W*‖∞ median {np.median(e100):.3g}, worst {max(e100):.3g}")
    tslow, _ = ten_integrators("extrapolated", seeds[:5], alpha=0.001)
    say(
        f"- ten robots, seeds 0–4, 20 s: worst robot ‖Ŵ − W*‖∞ {max(tslow['err']):.3g}, seeds all reached "
        f"{sum(v == 10 for v in tslow['reached'])}/5, collision-free {sum(tslow['collision_free'])}/5"
    )
    R["paper_alpha"] = {"one_20s": slow, "one_200s": slow100, "ten": tslow}

    # 3. unicycles
    cache = json.loads(a.cache.read_text()) if a.cache.exists() else {}
    a.cache.parent.mkdir(parents=True, exist_ok=True)
    uni = {}
    variants = {
        "paper": {"learning": "paper"},
        "extrapolated": {"learning": "extrapolated"},
        "potential-optimal (identity weights, fixed)": {"method": "potential-optimal"},
    }
    for name, v in variants.items():
        uni[name] = ten_unicycles(v, useeds, cache, a.cache)
    say(f"\n## 3. Unicycle, ten robots, default scenario, seeds 0–{useeds[-1]}: J_i / J_opt,i")
    say("")
    say("| controller | median | IQR | worst | robots | collision-free seeds | seeds all reached | diverged (seeds) |")
    say("|---|---|---|---|---|---|---|---|")
    for name, u in uni.items():
        x = np.array(u["ratio"])
        x = x[np.isfinite(x)]  # NaN: a robot that starts inside its goal region (J = J_opt = 0)
        say(
            f"| {name} | {np.median(x):.3f} | {q(x, 25):.3f}–{q(x, 75):.3f} | {np.max(x):.3f} | {len(x)} | "
            f"{sum(u['collision_free'])}/{len(useeds)} | {sum(v == 10 for v in u['reached'])}/{len(useeds)} | "
            f"{', '.join(map(str, u['diverged'])) or '—'} |"
        )
    miss = uni["paper"]["opt_not_reached"]
    say(
        "\n- robots: those with a finite ratio (a robot starting inside its goal region has J = J_opt = 0); diverged: "
        "the episode stopped (MuJoCo instability or (10) undefined after a pair came within r), no J for that seed"
    )
    say(
        f"- numerical optima that did not enter the goal region within the 10 s horizon: {miss} of {len(uni['paper']['ratio'])}"
    )
    say("\nOne unicycle alone (no neighbours, W^(0) = 0), 8 starts × 2 headings, J / J_opt:")
    say("")
    say("| controller | median | IQR | worst |")
    say("|---|---|---|---|")
    alone = {}
    for name, v in variants.items():
        alone[name] = one_unicycle(v, cache, a.cache)
        x = np.array(alone[name])
        x = x[np.isfinite(x)]
        say(f"| {name} | {np.median(x):.3f} | {q(x, 25):.3f}–{q(x, 75):.3f} | {np.max(x):.3f} |")
    R["one_unicycle"] = alone
    say(
        f"\n- the identity weights (potential-optimal) are not the unicycle's optimum: their Bellman residual (22) has "
        f"median |e|/‖z̃‖² = {identity_residual():.3f} over 20,000 states (positions uniform in [−8, 8]² m around the "
        "goal, headings uniform, bearing q^d); for the integrator it is 0 (W* exactly)"
    )
    R["unicycles"] = uni
    say(f"\n(bench wall time {time.time() - t0:.0f} s)")

    if not a.no_doc:
        figs = ROOT / "docs" / "figures"
        figs.mkdir(parents=True, exist_ok=True)
        plot(
            one_curves,
            figs / "learning_one_integrator.png",
            "one integrator, 16 starts: ||W^ - W*||_inf (dashed: 0.01)",
        )
        plot(
            {law: [(c[0], c[1][:, i]) for i in range(c[1].shape[1])] for law, c in ten_curves.items()},
            figs / "learning_ten_integrators.png",
            f"ten integrators, seed {seeds[0]}: ||W^_i - W*||_inf per robot",
        )
        plot(
            {"extrapolated, alpha = 0.001": slow_curves, "extrapolated, alpha = 10": one_curves["extrapolated"]},
            figs / "learning_paper_alpha.png",
            "one integrator, 16 starts: the paper's alpha = 0.001 vs 10",
        )
        (ROOT / "docs" / "learning_results.json").write_text(json.dumps(R, indent=1, default=float))
        write_doc(lines, a)
    return R


def write_doc(lines, a):
    from mj_saferl.core.critic import CRITIC_DEFAULTS as C

    head = f"""# Learning the optimum: the paper's law (23) and Bellman-error extrapolation

Measured with `python scripts/bench_learning.py --seeds {a.seeds}` (this page, its figures and
`docs/learning_results.json` are its output; section 3's numerical optima are cached in `runs/learning_jopt.json`).
No speed limit (the unconstrained problem). Defaults: α = {C.alpha:g}, F = 0 (unicycle 0.1), stabiliser margin
c = 0.25 (unicycle 0), switch on the applied control (21); `learning = "extrapolated"` with
extrapolation_points = {C.extrapolation_points}, extrapolation_radius = {C.extrapolation_radius:g} m,
extrapolation_gain = {C.extrapolation_gain:g}. See the end of this page for what the law is and why.

"""
    body = "\n".join(lines)
    figs = """

![one integrator](figures/learning_one_integrator.png)
![ten integrators](figures/learning_ten_integrators.png)
![paper alpha](figures/learning_paper_alpha.png)
"""
    tail_path = ROOT / "docs" / "learning_notes.md"
    tail = "\n" + tail_path.read_text() if tail_path.exists() else ""
    (ROOT / "docs" / "learning.md").write_text(head + body + figs + tail)


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
