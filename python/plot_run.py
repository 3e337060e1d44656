"""Redraw a run's figures (or a sweep's) with matplotlib, sized for one column of a paper.

    python plot_run.py RUN_DIR [--out DIR]      trajectories, errors, estimates (.png and .pdf)
    python plot_run.py --sweep SWEEP_DIR [--out DIR]     sweep-lines (.png and .pdf)

The same design rules as the Rust figures: 3.5 in wide, 8-9 pt DejaVu Sans, legends outside the
axes, followers told apart by dash as well as colour, the wrapped bearing error broken at its
+-pi jumps, |error| on log axes with each follower's settling time (from summary.json) marked,
pose triangles sized to the data.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import formation_log as fl  # noqa: E402

WIDTH = 3.5  # one paper column [in]
DASHES = ["-", "--", "-.", ":", (0, (8, 2.5)), (0, (4.5, 1.6, 1, 1.6, 1, 1.6))]
COLOURS = ["black", "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
           "#e377c2", "#17becf", "#bcbd22", "#393b79", "#ad494a"]
LINES = 10  # followers drawn as lines; beyond, a grey envelope stands for all of them

plt.rcParams.update({
    "font.family": "DejaVu Sans", "font.size": 8, "axes.labelsize": 8.5, "legend.fontsize": 7.5,
    "xtick.labelsize": 7.5, "ytick.labelsize": 7.5, "lines.linewidth": 1.0, "axes.linewidth": 0.6,
    "legend.frameon": True, "legend.edgecolor": "0.7", "legend.fancybox": False,
    "savefig.dpi": 300, "pdf.fonttype": 42, "axes.grid": True, "grid.color": "0.9",
    "grid.linewidth": 0.5,
})


def style(i: int, n: int) -> dict:
    """Line style of robot i of n: the leader solid black, followers cycling colour and dash."""
    if i == 0:
        return {"color": "black", "ls": "-", "lw": 1.4}
    if n > len(COLOURS):
        return {"color": plt.cm.viridis(0.9 * (i - 1) / max(n - 2, 1)), "ls": "-"}
    return {"color": COLOURS[i], "ls": DASHES[(i - 1) % len(DASHES)]}


def break_wraps(t: np.ndarray, a: np.ndarray):
    """t, a with a NaN wherever a wrapped angle jumps by more than pi (no vertical strokes)."""
    cut = np.flatnonzero(np.abs(np.diff(a)) > np.pi) + 1
    return np.insert(t, cut, np.nan), np.insert(a, cut, np.nan)


def legend_above(fig, axes, ncol: int, order=None):
    """One legend above the figure, outside every axes, each label once."""
    seen = {}
    for ax in np.atleast_1d(axes).ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    labels = sorted(seen, key=order) if order else list(seen)
    fig.legend([seen[lab] for lab in labels], labels, loc="lower center", bbox_to_anchor=(0.5, 1.0),
               ncol=min(ncol, len(labels)), handlelength=2.6, columnspacing=1.0)


def save(fig, out: Path, stem: str) -> None:
    for ext in ("png", "pdf"):
        fig.savefig(out / f"{stem}.{ext}", bbox_inches="tight", pad_inches=0.02)
    plt.close(fig)
    print(out / f"{stem}.png")


def load(run: Path):
    log = fl.open_log(run)
    df = log.to_pandas()
    robots = log.header["robots"]
    n = len(robots)
    wide = {c: df[c].to_numpy().reshape(-1, n) for c in ["x", "y", "theta", "err_l", "err_phi",
                                                       "m_hat", "i_hat"]}
    summary = json.loads((run / "summary.json").read_text()) if (run / "summary.json").exists() else {}
    return log, robots, log.t, wide, summary


def trajectories(run: Path, out: Path) -> None:
    log, robots, t, w, _ = load(run)
    n = len(robots)
    fig, ax = plt.subplots(figsize=(WIDTH, 3.0))
    x, y = w["x"], w["y"]
    extent = max(np.ptp(x), np.ptp(y), 1.0)
    l_d = [r["l_d"] for r in robots if r["parent"] is not None and r["l_d"] > 0]
    size = min([0.018 * extent] + [0.3 * min(l_d)] * bool(l_d))  # as the Rust figure sizes them
    # Pose instants: round times, dropped where the leader moved less than 4 triangles.
    s = np.concatenate([[0], np.cumsum(np.hypot(np.diff(x[:, 0]), np.diff(y[:, 0])))])
    marks = [0]
    for k in np.searchsorted(t, np.linspace(t[0], t[-1], 6)):
        k = min(k, len(t) - 1)
        if s[k] - s[marks[-1]] >= 4 * size and s[-1] - s[k] >= 4 * size:
            marks.append(k)
    if s[-1] - s[0] < 4 * size:
        marks = []
    marks.append(len(t) - 1)
    for k in marks:
        for i, r in enumerate(robots):
            if r["parent"] is not None:
                p = r["parent"]
                ax.plot([x[k, i], x[k, p]], [y[k, i], y[k, p]], color="0.8", lw=0.5, zorder=1)
    for i in reversed(range(n)):
        label = "leader" if i == 0 else (f"F{i}" if n <= len(COLOURS) else None)
        ax.plot(x[:, i], y[:, i], label=label, zorder=2, **style(i, n))
        ax.plot(x[0, i], y[0, i], "o", mfc="none", ms=4, mew=0.8, color=style(i, n)["color"])
        for k in marks:
            th = w["theta"][k, i]
            c, sn = np.cos(th), np.sin(th)
            tri = np.array([(1, 0), (-0.6, 0.55), (-0.6, -0.55)]) * size
            pts = np.c_[x[k, i] + tri[:, 0] * c - tri[:, 1] * sn, y[k, i] + tri[:, 0] * sn + tri[:, 1] * c]
            ax.fill(pts[:, 0], pts[:, 1], color=style(i, n)["color"], zorder=3, lw=0)
    ax.plot([], [], "o", mfc="none", color="0.35", ms=4, label="start")
    ax.plot([], [], ">", color="0.35", ms=4, ls="none",
            label="pose at t = " + ", ".join(f"{t[k]:g}" for k in marks) + " s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px]")
    # Above the axes themselves (equal aspect leaves the figure's top elsewhere), in one row
    # each for robots and marks.
    h, lab = ax.get_legend_handles_labels()
    key = {lab: (lab != "leader", lab.startswith(("start", "pose")), len(lab), lab) for lab in lab}
    order = sorted(range(len(lab)), key=lambda j: key[lab[j]])
    ax.legend([h[j] for j in order], [lab[j] for j in order], loc="lower center",
              bbox_to_anchor=(0.5, 1.02), ncol=min(4, len(lab)), handlelength=2.6, columnspacing=1.0)
    save(fig, out, "trajectories")


def errors(run: Path, out: Path) -> None:
    log, robots, t, w, summary = load(run)
    n = len(robots)
    fol = [i for i, r in enumerate(robots) if r["parent"] is not None]
    lines = fol[:LINES]
    settle = {f["id"]: f["settling_time_s"] for f in summary.get("followers", [])}
    frac, band_phi = 0.05, 0.05  # the settling band is in the scenario, not in summary.json
    scen = run / "scenario.toml"
    if scen.exists():
        import tomllib
        m = tomllib.loads(scen.read_text()).get("metrics", {})
        frac, band_phi = m.get("settle_l_frac", frac), m.get("settle_phi", band_phi)
    fig, axes = plt.subplots(2, 2, figsize=(WIDTH, 3.3), sharex=True)
    for c, (col, sym) in enumerate([("err_l", "l − l_d [px]"), ("err_phi", "φ − φ_d [rad]")]):
        lin, log_ax = axes[c]
        e = w[col]
        if len(fol) > LINES:
            env = np.nanmax(np.abs(e[:, fol]), axis=1)
            lin.fill_between(t, -env, env, color="0.82", lw=0, label=f"max |error|, all {len(fol)}")
            log_ax.fill_between(t, 1e-300, env, color="0.82", lw=0)
        for j, i in enumerate(lines):
            st = style(i, n) if n <= len(COLOURS) else {"color": COLOURS[1 + j % 11], "ls": DASHES[j % 6]}
            tt, ee = break_wraps(t, e[:, i]) if c == 1 else (t, e[:, i])
            lin.plot(tt, ee, label=f"F{i}", **st)
            log_ax.semilogy(t, np.abs(e[:, i]), **st)
            band = frac * robots[i]["l_d"] if c == 0 else band_phi
            ts = settle.get(i)
            if ts is not None:
                log_ax.plot([ts], [band], "o", ms=3.5, color=st["color"], mec="white", mew=0.5, zorder=4)
                log_ax.vlines(ts, 1e-300, band, color=st["color"], ls=":", lw=0.6)
        bands = {frac * robots[i]["l_d"] if c == 0 else band_phi for i in fol}
        if len(bands) == 1:
            b = bands.pop()
            log_ax.axhline(b, color="0.35", ls="--", lw=0.6, label="settling band")
            lin.axhline(b, color="0.35", ls="--", lw=0.6)
            lin.axhline(-b, color="0.35", ls="--", lw=0.6)
        if c == 1 and np.nanmax(np.abs(e[:, fol])) > np.pi / 2:
            lin.set_ylim(-np.pi, np.pi)
            lin.set_yticks([-np.pi, 0, np.pi], ["−π", "0", "π"])
        top = np.nanmax(np.abs(e[:, lines]))
        floor = max(np.nanmin(np.abs(e[:, lines])[np.abs(e[:, lines]) > 0], initial=top), top * 1e-5)
        log_ax.set_ylim(min(floor, 0.5 * band_phi if c else 0.5 * frac * min(r["l_d"] or 1 for r in robots if r["parent"] is not None)), top * 1.5)
        lin.set_ylabel(sym)
        log_ax.set_ylabel("|" + sym.split(" [")[0] + "| [" + sym.split(" [")[1])
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[1, 1].plot([], [], "o", ms=3.5, color="0.35", ls=":", lw=0.6, label="settling time")
    fig.tight_layout(pad=0.3, h_pad=0.4, w_pad=0.6)
    legend_above(fig, axes, 5)
    save(fig, out, "errors")


def estimates(run: Path, out: Path) -> None:
    log, robots, t, w, _ = load(run)
    if log.header.get("level") != "dynamic":
        return
    n = len(robots)
    fig, axes = plt.subplots(2, 1, figsize=(WIDTH, 3.0), sharex=True)
    for ax, col, sym in zip(axes, ["m_hat", "i_hat"], [r"$\hat{m}$ [kg]", r"$\hat{I}$ [kg px²]"]):
        v = np.where(w[col] == 0, np.nan, w[col])  # the last step carries no command
        for i in reversed(range(n)):
            ax.plot(t, v[:, i], label="leader" if i == 0 else f"F{i}", **style(i, n))
        ax.set_ylabel(sym)
    axes[1].set_xlabel("t [s]")
    fig.tight_layout(pad=0.3)
    legend_above(fig, axes, 6, order=lambda lab: (lab != "leader", int(lab[1:]) if lab[1:].isdigit() else 0))
    save(fig, out, "estimates")


def sweep(folder: Path, out: Path) -> None:
    """RMS separation error against latency, one line per loss: median over seeds of the mean
    over followers, shaded min-max over seeds; failed runs (status column, when present) left out."""
    import pandas as pd

    df = pd.read_csv(folder / "sweep.csv")
    if "status" in df:
        df = df[df["status"].fillna("ok") == "ok"]
    per_seed = df.groupby(["loss", "latency_ms", "seed"])["rms_err_l"].mean().reset_index()
    stats = per_seed.groupby(["loss", "latency_ms"])["rms_err_l"].agg(["median", "min", "max"])
    fig, ax = plt.subplots(figsize=(WIDTH, 2.4))
    for j, (loss, g) in enumerate(stats.groupby(level="loss")):
        lat = g.index.get_level_values("latency_ms")
        colour = COLOURS[1 + j % 11]
        ax.fill_between(lat, g["min"], g["max"], color=colour, alpha=0.18, lw=0)
        ax.plot(lat, g["median"], ls=DASHES[j % 6], marker="os^Dv<"[j % 6], ms=3.5, color=colour,
                label=f"loss {loss:g}")
    if stats["median"].max() > 100 * max(stats["median"].min(), 1e-12):
        ax.set_yscale("log")
    ax.set_xlabel("latency [ms]")
    ax.set_ylabel("RMS |l − l_d| [px]")
    fig.tight_layout(pad=0.3)
    legend_above(fig, ax, 5)
    save(fig, out, "sweep-lines")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", nargs="?", type=Path, help="a run folder (log.bin, summary.json)")
    ap.add_argument("--sweep", type=Path, help="a sweep folder (sweep.csv)")
    ap.add_argument("--out", type=Path, help="where to write the figures (default: the folder)")
    a = ap.parse_args()
    if (a.run is None) == (a.sweep is None):
        ap.error("give a RUN_DIR or --sweep SWEEP_DIR")
    src = a.run or a.sweep
    out = a.out or src
    out.mkdir(parents=True, exist_ok=True)
    if a.sweep:
        sweep(a.sweep, out)
    else:
        trajectories(a.run, out)
        errors(a.run, out)
        estimates(a.run, out)


if __name__ == "__main__":
    main()
