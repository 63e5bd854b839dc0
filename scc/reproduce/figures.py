"""PNG figures of Sec. V from experiment results (matplotlib, Agg backend).

One file per paper figure: ``fig05.png`` ... ``fig14.png``. Each drawing function takes the
results by experiment name and returns the path it wrote, or None when a result it needs is
missing (e.g. an interrupted or partial run).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from . import analysis as an  # noqa: E402
from .experiments import SWEEP_LAMBDA, SWEEP_P_REQ, SWEEP_RMSE_M, SWEEP_SCHEMES  # noqa: E402
from .headline import UAV, UE, UE1_UAVS  # noqa: E402
from ..run_figure.outcomes import outcome_handles, outcome_markers, outcomes  # noqa: E402

DPI = 130
COLORS = {"proposed": "tab:blue", "continuous": "tab:green", "periodic": "tab:orange",
          "none": "tab:red"}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _label(ax: plt.Axes, letter: str, title: str) -> None:
    ax.set_title(f"({letter}) {title}", fontsize=10, loc="left")


# ------------------------------------------------------------------------- panels

def plot_deviation(ax: plt.Axes, res: dict, uav: int = UAV) -> None:
    """UAV_A deviation from its HP in x and y with the ±3σ envelope (Fig. 5b-7b, 9a/b)."""
    dev = an.deviation(res, uav)
    env = an.envelope_3sigma(res, uav)
    t = np.arange(len(dev), dtype=float)
    for c, (axis, color) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
        ax.plot(t, dev[:, c], color=color, lw=1.3, label=f"Δq_{axis}")
        ax.plot(t, env[:, c], color=color, lw=0.9, ls="--", label=f"±3σ_{axis}")
        ax.plot(t, -env[:, c], color=color, lw=0.9, ls="--")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"UAV_A {uav} deviation (m)")
    ax.set_xlim(0, len(dev) + 1.5)
    ax.legend(fontsize=7, ncol=4, loc="upper left")
    ax.grid(alpha=0.3)


def plot_ue(ax: plt.Axes, res: dict, ue: int = UE, log: bool = False) -> None:
    """UE's theoretical RMSE √E[MSE] (eq. 38), realised ILS error and √MSE_req (Fig. 5c ...)."""
    req = res["config"]["positioning"]["mse_req_m2"]
    mse = an.series(res, "exp_mse")[:, ue - 1]
    err = an.series(res, "ils_err")[:, ue - 1]
    t = an.slot_times(len(mse))
    rmse = np.sqrt(mse)
    ax.plot(t, rmse, color="tab:blue", lw=1.4, label="theoretical RMSE √E[MSE]")
    ax.plot(t, 3 * rmse, color="tab:blue", lw=0.7, ls=":", label="3 × theoretical RMSE")
    ax.plot(t, err, color="k", lw=0.8, marker=".", ms=3, label="ILS position error")
    ax.axhline(math.sqrt(req), color="tab:red", ls="--", lw=1.1,
               label=f"√MSE_req = {math.sqrt(req):g} m")
    fail = mse > req
    if fail.any():
        ax.scatter(t[fail], rmse[fail], color="tab:red", s=7, zorder=5,
                   label="service failure (E[MSE] > MSE_req)")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"UE {ue} (m)")
    ax.set_xlim(0, len(mse) + 1)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)


def plot_schedule(ax: plt.Axes, res: dict, uavs: tuple[int, ...]) -> None:
    """Sensing scheduling and execution per slot (Fig. 7c/d, 9c/d, 10c/d, 11c/d): succeeded,
    failed (fading), failed because the link was blocked, and the blocked periods (grey)."""
    cat = outcomes(*(an.series(res, k) for k in ("phi", "success", "blocked")))
    outcome_markers(ax, an.slot_times(len(cat)), cat, uavs)
    ax.legend(handles=outcome_handles(), fontsize=7, ncol=4, loc="upper left", framealpha=0.9,
              handletextpad=0.2, columnspacing=0.8)
    ax.set_ylim(-0.6, len(uavs) - 0.4 + (0.6 if len(uavs) == 1 else 0.5))
    ax.set_xlim(0, len(cat) + 1.5)
    ax.set_xlabel("time (s)")
    ax.grid(axis="x", alpha=0.3)


def _bars(ax: plt.Axes, labels: list[str], groups: dict[str, np.ndarray], ylabel: str,
          log: bool = False, fmt: str | None = None) -> None:
    x = np.arange(len(labels))
    w = 0.8 / len(groups)
    for k, (name, vals) in enumerate(groups.items()):
        bars = ax.bar(x + (k - (len(groups) - 1) / 2) * w, vals, w, label=name,
                      color=COLORS.get(name.split()[0], None))
        if fmt:
            ax.bar_label(bars, fmt=fmt, fontsize=6, padding=1)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.legend(fontsize=7, loc="upper right", ncol=len(groups))
    ax.grid(axis="y", alpha=0.3)


def plot_map(ax: plt.Axes, res: dict) -> None:
    """System status (Fig. 5a, 6a): UAV_B beacons and their BSs, UAV_A hovering points and
    positions at the end of the run, UEs, the serving links of every UE (UE 1's bold) and the
    sensing links of UAV_A 7 to its three UAV_B. The geometry is rebuilt from the result's
    resolved scenario."""
    from ..config import scenario_from_dict
    from ..world import World
    w = World.build(scenario_from_dict(res["config"], "map"))
    dev = np.asarray(an.series(res, "dev"))[-1] if "dev" in res.get("series", {}) else \
        np.zeros((w.n_uav, 2))
    pos = w.hps + dev
    for m, serving in enumerate(w.serving):
        for j in serving:
            bold = m == UE - 1
            ax.plot([w.ues[m, 0], pos[j, 0]], [w.ues[m, 1], pos[j, 1]],
                    color="tab:purple" if bold else "0.75", lw=1.4 if bold else 0.5,
                    zorder=1, label="serving link (UE 1)" if bold and j == serving[0] else None)
    for i in w.triples[UAV - 1]:
        ax.plot([pos[UAV - 1, 0], w.beacons[i, 0]], [pos[UAV - 1, 1], w.beacons[i, 1]],
                color="tab:cyan", lw=1.0, ls="--", zorder=1,
                label=f"sensing link (UAV_A {UAV})" if i == w.triples[UAV - 1][0] else None)
    ax.scatter(*w.beacons.T, marker="^", s=50, color="tab:green", label="UAV_B", zorder=3)
    ax.scatter(*w.bss.T, marker="s", s=25, color="0.3", label="BS", zorder=3)
    ax.scatter(*w.hps.T, marker="x", s=40, color="tab:red", label="UAV_A hovering point",
               zorder=3)
    ax.scatter(*pos.T, marker="o", s=28, facecolors="none", edgecolors="tab:red",
               label=f"UAV_A at {len(an.series(res, 'phi'))} s", zorder=4)
    ax.scatter(*w.ues.T, marker=".", s=30, color="tab:blue", label="UE", zorder=3)
    ax.annotate("UE 1", w.ues[UE - 1], textcoords="offset points", xytext=(4, 4), fontsize=7)
    for j in range(w.n_uav):
        ax.annotate(f"A{j + 1}", w.hps[j], textcoords="offset points", xytext=(4, -9),
                    fontsize=7, color="tab:red")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)


# ------------------------------------------------------------------------- figures

def fig_single_system(res: dict, path: Path, title: str, with_schedule: bool) -> Path:
    """Fig. 5 / Fig. 6: the system status map (a), one system's UAV_A 7 control error (b) and
    UE 1 performance (c)."""
    ratios = [2.2, 1, 0.45, 1] if with_schedule else [2.2, 1, 1]
    fig, axes = plt.subplots(len(ratios), 1, figsize=(8, 2.6 * sum(ratios) + 0.4),
                             constrained_layout=True, gridspec_kw={"height_ratios": ratios})
    plot_map(axes[0], res)
    _label(axes[0], "a", "system status")
    axes = axes[1:]
    plot_deviation(axes[0], res)
    _label(axes[0], "b", f"UAV control error (UAV_A {UAV})")
    if with_schedule:
        plot_schedule(axes[1], res, (UAV,))
        _label(axes[1], "b'", f"sensing scheduling and execution (UAV_A {UAV})")
    plot_ue(axes[-1], res)
    _label(axes[-1], "c", f"positioning performance (UE {UE})")
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def fig05(r: dict, out: Path) -> Path | None:
    res = r.get("fig05_conventional")
    if res is None:
        return None
    return fig_single_system(res, out / "fig05.png", "Fig. 5 - conventional system (no sensing, "
                             "no control), 60 s [batch engine]", with_schedule=False)


def fig06(r: dict, out: Path) -> Path | None:
    res = r.get("fig06_proposed")
    if res is None:
        return None
    return fig_single_system(res, out / "fig06.png", "Fig. 6 - proposed co-design scheme, 60 s "
                             "[batch engine]", with_schedule=True)


def fig_two_schemes(left: dict, right: dict, path: Path, title: str,
                    panels: tuple[str, ...], names: tuple[str, str],
                    uavs: tuple[int, ...] = (UAV,)) -> Path:
    """Two schemes side by side, one row per panel kind ('dev', 'sched', 'ue')."""
    ratios = [(0.45 if len(uavs) == 1 else 0.8) if k == "sched" else 1 for k in panels]
    fig, axes = plt.subplots(len(panels), 2, figsize=(13, 2.8 * sum(ratios) + 0.4),
                             constrained_layout=True, squeeze=False,
                             gridspec_kw={"height_ratios": ratios})
    letters = iter("abcdefgh")
    for row, kind in enumerate(panels):
        for col, res in enumerate((left, right)):
            ax = axes[row, col]
            if kind == "dev":
                plot_deviation(ax, res)
                what = f"UAV control error (UAV_A {UAV})"
            elif kind == "sched":
                plot_schedule(ax, res, uavs)
                what = "sensing scheduling and execution (UAV_A " + \
                    ", ".join(map(str, uavs)) + ")"
            else:
                plot_ue(ax, res)
                what = f"positioning performance (UE {UE})"
            _label(ax, next(letters), f"{names[col]}: {what}")
        if kind == "dev":
            lim = max(abs(a) for ax in axes[row] for a in ax.get_ylim())
            for ax in axes[row]:
                ax.set_ylim(-lim, lim)
        if kind == "ue":
            top = max(ax.get_ylim()[1] for ax in axes[row])
            for ax in axes[row]:
                ax.set_ylim(0, top)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def fig07(r: dict, out: Path) -> Path | None:
    cont, prop = r.get("fig07_continuous"), r.get("fig06_proposed")
    if cont is None or prop is None:
        return None
    return fig_two_schemes(cont, prop, out / "fig07.png", "Fig. 7 - continuous vs proposed, "
                           "60 s [batch engine]", ("dev", "sched", "ue"),
                           ("continuous", "proposed"))


def fig08(r: dict, out: Path) -> Path | None:
    """Fig. 8: scheduling (a) and symbols (b) per UAV_A, overall (c); 60 s and long run."""
    runs = [("60 s", r.get("fig06_proposed"), r.get("fig07_continuous")),
            ("long run", r.get("fig08_long_proposed"), r.get("fig08_long_continuous"))]
    runs = [x for x in runs if x[1] is not None and x[2] is not None]
    if not runs:
        return None
    fig, axes = plt.subplots(len(runs), 3, figsize=(14, 3.4 * len(runs)),
                             constrained_layout=True, squeeze=False,
                             gridspec_kw={"width_ratios": [3, 3, 2]})
    for row, (label, prop, cont) in enumerate(runs):
        n = f"{prop['slots']:,} slots"
        ps, py = an.per_uav_rates(prop)
        cs, cy = an.per_uav_rates(cont)
        uavs = [str(u["uav"]) for u in prop["metrics"]["per_uav"]]
        _bars(axes[row, 0], uavs, {"continuous": cs, "proposed": ps}, "schedules / s",
              fmt="%.2f")
        axes[row, 0].set_ylim(0, 1.3 * cs.max())
        axes[row, 1].set_ylim(0, 1.3 * cy.max())
        axes[row, 0].set_xlabel("UAV_A")
        _label(axes[row, 0], "a", f"scheduling per UAV_A ({label}, {n})")
        _bars(axes[row, 1], uavs, {"continuous": cy, "proposed": py}, "symbols / s", fmt="%.0f")
        axes[row, 1].set_xlabel("UAV_A")
        _label(axes[row, 1], "b", f"symbols per UAV_A ({label}, {n})")
        ax = axes[row, 2]
        (p_s, p_y), (c_s, c_y) = an.overall_rates(prop), an.overall_rates(cont)
        ax2 = ax.twinx()
        b1 = ax.bar([-0.2, 0.8], [c_s, 0], 0.4, color=COLORS["continuous"], label="continuous")
        b2 = ax.bar([0.2, 1.2], [p_s, 0], 0.4, color=COLORS["proposed"], label="proposed")
        b3 = ax2.bar([0.8], [c_y], 0.4, color=COLORS["continuous"])
        b4 = ax2.bar([1.2], [p_y], 0.4, color=COLORS["proposed"])
        for b, fmt in ((b1, "%.3f"), (b2, "%.3f"), (b3, "%.1f"), (b4, "%.1f")):
            labels = [fmt % v.get_height() if v.get_height() else "" for v in b]
            (ax2 if b in (b3, b4) else ax).bar_label(b, labels=labels, fontsize=7)
        ax.set_xticks([0, 1], ["scheduling\n(schedules/s, left)", "symbols\n(symbols/s, right)"],
                      fontsize=8)
        ax.set_ylabel("schedules / UAV_A / s")
        ax2.set_ylabel("symbols / UAV_A / s")
        ax.set_ylim(0, 1.3 * c_s)
        ax2.set_ylim(0, 1.3 * c_y)
        ax.legend(fontsize=7, loc="upper right", ncol=2)
        red_s, red_y = 1 - p_s / c_s, 1 - p_y / c_y
        _label(ax, "c", f"overall: -{100 * red_s:.1f} % sched., -{100 * red_y:.1f} % symbols")
    fig.suptitle("Fig. 8 - resource consumption, continuous vs proposed [batch engine]",
                 fontsize=11)
    return _save(fig, out / "fig08.png")


def fig09(r: dict, out: Path) -> Path | None:
    per, prop = r.get("fig09_periodic"), r.get("fig09_proposed")
    if per is None or prop is None:
        return None
    return fig_two_schemes(per, prop, out / "fig09.png", "Fig. 9 - periodic vs proposed, low "
                           "success rate (P_req = 0.70), 120 s [batch engine]", ("dev", "sched"),
                           ("periodic", "proposed"))


def fig10(r: dict, out: Path) -> Path | None:
    per, prop = r.get("fig09_periodic"), r.get("fig09_proposed")
    if per is None or prop is None:
        return None
    return fig_two_schemes(per, prop, out / "fig10.png", "Fig. 10 - periodic vs proposed, low "
                           "success rate (P_req = 0.70), 120 s [batch engine]", ("ue", "sched"),
                           ("periodic", "proposed"), uavs=UE1_UAVS)


def fig11(r: dict, out: Path) -> Path | None:
    """Fig. 11 from the SIL runs: UE 1 (a, b), UAV_A 4, 6, 7 schedules (c, d), per-UE failure
    rates (e) with the batch engine's values marked on top."""
    per, prop = r.get("fig11_periodic_sil"), r.get("fig11_proposed_sil")
    if per is None or prop is None:
        return None
    fig = plt.figure(figsize=(13, 10.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 1.1])
    letters = iter("abcd")
    for col, (res, name) in enumerate(((per, "periodic"), (prop, "proposed"))):
        ax = fig.add_subplot(grid[0, col])
        plot_ue(ax, res)
        peak = max(np.sqrt(an.series(x, "exp_mse")[:, UE - 1]).max() for x in (per, prop))
        ax.set_ylim(0, max(15.0, 1.3 * peak))
        _label(ax, next(letters), f"{name}: positioning performance (UE {UE})")
    for col, (res, name) in enumerate(((per, "periodic"), (prop, "proposed"))):
        ax = fig.add_subplot(grid[1, col])
        plot_schedule(ax, res, UE1_UAVS)
        _label(ax, next(letters), f"{name}: sensing (UAV_A 4, 6, 7 serve UE 1)")
    ax = fig.add_subplot(grid[2, :])
    fp = np.array(per["metrics"]["service_failure_rate_per_ue"])
    fq = np.array(prop["metrics"]["service_failure_rate_per_ue"])
    ues = [str(m + 1) for m in range(len(fp))]
    _bars(ax, ues, {"periodic (SIL)": fp, "proposed (SIL)": fq}, "service failure rate",
          fmt="%.3f")
    x = np.arange(len(ues))
    for k, scheme in enumerate(("periodic", "proposed")):
        batch = r.get(f"fig11_{scheme}_batch")
        if batch is not None:
            fb = batch["metrics"]["service_failure_rate_per_ue"]
            ax.scatter(x + (k - 0.5) * 0.4, fb, marker="_", color="k", s=120, zorder=5,
                       label="batch engine" if k == 0 else None)
    ax.legend(fontsize=8)
    ax.set_xlabel("UE")
    _label(ax, "e", "service failure rate of each UE (bars: SIL in lockstep; ticks: batch engine)")
    fig.suptitle("Fig. 11 - periodic vs proposed under intermittent link blocking (UAV_A 4: "
                 "63-72 s, 6: 98-103 s, 7: 20-24 s), 120 s [SIL]", fontsize=11)
    return _save(fig, out / "fig11.png")


SWEEP_METRICS = {
    "fig12": ("service_failure_rate", "service failure rate", True),
    "fig13": ("scheduling_rate", "schedules / UAV_A / s", False),
    "fig14": ("symbols_rate", "symbols / UAV_A / s", False),
}


def _heatmap(fig: plt.Figure, ax: plt.Axes, grid: np.ndarray, label: str, log: bool) -> None:
    data = np.ma.masked_invalid(grid)
    norm = None
    if log:
        pos = grid[np.isfinite(grid) & (grid > 0)]
        floor = pos.min() / 2 if pos.size else 1e-7
        data = np.ma.masked_invalid(np.where(grid > 0, grid, floor))
        norm = LogNorm(vmin=floor, vmax=max(float(np.nanmax(grid)), floor * 10))
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.9")
    im = ax.imshow(data, origin="lower", cmap=cmap, norm=norm, aspect="auto")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_xticks(range(len(SWEEP_P_REQ)), [f"{p:.2f}" for p in SWEEP_P_REQ])
    ax.set_yticks(range(len(SWEEP_LAMBDA)), [f"{v:.1f}" for v in SWEEP_LAMBDA])
    ax.set_xlabel("success rate P_req^(c)")
    ax.set_ylabel("scaling factor λ")
    vmax = np.nanmax(grid) if np.isfinite(grid).any() else 0
    for i in range(grid.shape[0]):
        for k in range(grid.shape[1]):
            v = grid[i, k]
            if not np.isfinite(v):
                continue
            text = (f"{v:.1e}" if v else "0") if log else (f"{v:.3f}" if vmax < 10 else f"{v:.1f}")
            ax.text(k, i, text, ha="center", va="center", fontsize=6.5,
                    color="w" if (log or v < 0.6 * vmax) else "k")


def fig_sweep(r: dict, out: Path, fig_name: str) -> Path | None:
    """Fig. 12/13/14: (a) metric vs required RMSE for three schemes, (b) λ × P_req heat map."""
    key, label, log = SWEEP_METRICS[fig_name]
    curves = {s: an.sweep_curve(r, s, SWEEP_RMSE_M, key) for s in SWEEP_SCHEMES}
    grid = an.lambda_p_grid(r, SWEEP_LAMBDA, SWEEP_P_REQ, key)
    if all(np.isnan(c).all() for c in curves.values()) and np.isnan(grid).all():
        return None
    slots = sorted({res["slots"] for name, res in r.items() if name.startswith("fig12")})
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.2), constrained_layout=True,
                                 gridspec_kw={"width_ratios": [1.1, 1]})
    markers = {"proposed": "o", "periodic": "s", "continuous": "^"}
    floor = 0.5 / (max(slots) * 15) if slots else 1e-7     # half of one UE-slot in a run
    for scheme, vals in curves.items():
        v = np.where(vals > 0, vals, floor) if log else vals
        ax.plot(SWEEP_RMSE_M, v, marker=markers[scheme], color=COLORS[scheme], label=scheme,
                ms=5, alpha=0.9)
        if log:
            zero = vals == 0
            ax.scatter(np.asarray(SWEEP_RMSE_M)[zero], v[zero], marker=markers[scheme], s=40,
                       facecolors="w", edgecolors=COLORS[scheme], zorder=5)
    if log:
        ax.set_yscale("log")
        ax.axhline(floor, color="0.5", ls=":", lw=0.8)
        ax.text(SWEEP_RMSE_M[-1], floor * 1.4, "no failure in the run (open markers)",
                ha="right", fontsize=7, color="0.4")
    ax.set_xlabel("required RMSE √MSE_req (m)")
    ax.set_ylabel(label)
    ax.set_xticks(SWEEP_RMSE_M)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _label(ax, "a", f"{label} vs required RMSE")
    _heatmap(fig, bx, grid, label, log)
    _label(bx, "b", f"proposed: {label}")
    fig.suptitle(f"Fig. {int(fig_name[3:])} - {label}, {', '.join(f'{s:,}' for s in slots)} "
                 f"slots per point [batch engine]", fontsize=11)
    return _save(fig, out / f"{fig_name}.png")


FIGURES: dict[str, Callable[[dict, Path], Path | None]] = {
    "fig05": fig05, "fig06": fig06, "fig07": fig07, "fig08": fig08, "fig09": fig09,
    "fig10": fig10, "fig11": fig11,
    "fig12": lambda r, o: fig_sweep(r, o, "fig12"),
    "fig13": lambda r, o: fig_sweep(r, o, "fig13"),
    "fig14": lambda r, o: fig_sweep(r, o, "fig14"),
}


def draw_all(results: dict[str, dict], out: Path) -> dict[str, Path | None]:
    """Every figure whose results are present; {figure: path or None}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return {name: draw(results, out) for name, draw in FIGURES.items()}
