"""Run a sheared 2D granular layer: config -> simulation, analysis, summary, and the run folder.

It builds the cell of the configuration, compacts it under the load, drags the plate for
run.t_shear and analyses the friction force F(t) (the spring force): slip events, P(S) of the
force drops and of the plate displacements with their maximum-likelihood exponents β′, the
time-averaged friction force and maximum friction force, and the momentum balance
(time-averaged force on the bottom wall against the spring force).  The run folder
(:func:`run_shear`) holds ``config.toml`` (resolved), ``series.csv`` (the sampled record, if
output.series), ``events.csv``, ``pdf.csv``, ``plots/friction.png``, ``plots/pdf.png`` and,
last, ``summary.json``.

:func:`simulate` and :func:`analyse` are the two halves, also used by ``studies/granular_shear.py``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

#: impact speed at which the Hertz contact time (eq. 7, t_c ∝ v^-1/5) sets the step of a Hertzian cell
HERTZ_V_REF = 0.1


# ----------------------------------------------------------------------------- compute
def cell_from_config(cfg):
    """The uncompacted cell of a validated configuration (deterministic for grains.seed)."""
    from . import model as sh
    g, c, p = cfg.grains, cfg.cell, cfg.plate
    rng = np.random.default_rng(g.seed)
    d = sh.sample_diameters(g.n, g.distribution, g.d_min, g.d_max, g.d, g.exponent, rng)
    cell = sh.build_cell(g.n, c.Lx, d, c.wall_diameter, c.wall_jitter, rng, c.fill_fraction, 1.0, p.W, p.k, p.v,
                         g.density, c.gravity)
    s = cell.n_free + cell.n_bottom
    cell.plate_mass = float(cell.m[s:].sum()) if p.mass is None else float(p.mass)
    return cell


def simulate(cfg, progress: bool = False, desc: str = "shear") -> dict:
    """Build, compact and shear the cell of a validated configuration.

    Returns {"pack": record, "shear": record (time from the start of shear), "dt", "steps", "wall_s",
    "particle_steps_per_s", "n_rebuilds", "cell", "engine", "threads"} (run.engine on run.threads threads:
    the same bits whichever).
    """
    from . import model as sh
    from .config import laws_from_config
    cell = cell_from_config(cfg)
    laws = laws_from_config(cfg)
    r = cfg.run
    dt = sh.min_contact_time(cell, laws, HERTZ_V_REF) / r.steps_per_tc
    sim = sh.Simulation(cell, laws, dt, r.skin, engine=r.engine, threads=r.threads)
    every = max(1, int(round(r.sample_dt / dt)))
    n_pack = int(math.ceil(r.t_pack / dt))
    n_shear = int(math.ceil(r.t_shear / dt))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_pack + n_shear, desc=desc, unit="step", unit_scale=True, mininterval=1.0)
    try:
        t0 = time.perf_counter()
        pack = sh.pack_cell(sim, r.t_pack, every, bar) if n_pack else {}
        t1 = time.perf_counter()
        step0 = sim.step
        sim.set_drive(v=cfg.plate.v, force=cfg.plate.preload * cfg.plate.W)     # pre-stretched spring
        t_start = sim.time
        rec = sim.run(n_shear, every, bar)
        t2 = time.perf_counter()
    finally:
        if bar is not None:
            bar.close()
    rec["t"] = rec["t"] - t_start
    return {"pack": pack, "shear": rec, "dt": dt, "steps": sim.step - step0, "pack_steps": step0,
            "wall_s": t2 - t1, "pack_wall_s": t1 - t0,
            "particle_steps_per_s": cell.n_free * (sim.step - step0) / max(t2 - t1, 1e-12),
            "n_rebuilds": sim.n_rebuilds, "cell": cell, "t_start": t_start, "engine": sim.engine,
            "threads": sim.n_threads}


def min_rest(cfg, plate_mass: float) -> float:
    """The shortest rest of the plate that counts as a stick: a quarter of the plate–spring period
    2π(M/k)^(1/2) (an oscillating plate passes through V = 0 much faster)."""
    return 0.5 * math.pi * math.sqrt(plate_mass / cfg.plate.k)


def analyse(rec: dict, cfg, plate_mass: float) -> dict:
    """Events, P(S), power-law fits and averages of a shear record (the part after run.t_transient).

    Sizes: ``force`` = the drop of the spring force ΔF, ``displacement`` = the plate's slip ΔX.  Both
    cutoffs are fitted (``fits_by_cutoff``: s_min = events.cutoff_factor × the threshold δ for ΔF and
    × δ/k for ΔX, or the KS choice); ``fits`` is the configured one.  A fit that is not possible (too few
    events) has beta None and a reason.
    """
    from .. import events as E
    sel = rec["t"] >= cfg.run.t_transient
    t, F, X = rec["t"][sel], rec["F_spring"][sel], rec["X"][sel]
    W = cfg.plate.W
    V = rec["VX"][sel]
    t_rest = min_rest(cfg, plate_mass)
    ev = E.find_events(t, F, X, cfg.events.threshold * W, V, cfg.plate.v, min_rest=t_rest)
    out = {"events": ev, "stick_fraction": E.stick_fraction(t, V, cfg.plate.v, min_rest=t_rest), "min_rest": t_rest,
           "window": [float(t[0]), float(t[-1])] if t.size else [0.0, 0.0],
           "averages": E.friction_averages(t, F, ev, ev["from_stick"]) if t.size > 1 else {}}
    e = cfg.events
    delta = cfg.events.threshold * W
    pdfs = {}
    by_cutoff = {"threshold": {}, "ks": {}}
    for name, key, smin in (("force", "dF", e.cutoff_factor * delta),
                            ("displacement", "dX", e.cutoff_factor * delta / cfg.plate.k)):
        S = ev[key]
        S = S[S > 0]
        pdfs[name] = E.log_binned_pdf(S, e.n_bins)
        for cut, arg in (("threshold", smin), ("ks", "auto")):
            try:
                by_cutoff[cut][name] = E.fit_power_law(S, arg, None, e.min_tail)
            except ValueError as err:
                by_cutoff[cut][name] = {"beta": None, "err": None, "n": int(np.sum(S >= smin)) if cut == "threshold"
                                        else int(S.size), "s_min": smin if cut == "threshold" else None,
                                        "s_max": None, "reason": str(err)}
    out["fits"] = by_cutoff[e.cutoff]
    out["fits_by_cutoff"] = by_cutoff
    out["pdfs"] = pdfs
    Fs, Fb = rec["F_spring_mean"][sel], rec["F_bottom_x_mean"][sel]
    ms, mb = float(np.mean(Fs)) if Fs.size else float("nan"), float(np.mean(Fb)) if Fb.size else float("nan")
    out["momentum_balance"] = {"F_spring_mean": ms, "F_bottom_x_mean": mb,
                               "relative_difference": abs(mb - ms) / abs(ms) if ms else float("nan"),
                               "F_bottom_y_mean": float(np.mean(rec["F_bottom_y_mean"][sel])) if Fs.size else None}
    dY = rec["Y"][sel]
    out["dilatancy"] = {"Y_mean": float(dY.mean()) if dY.size else None, "Y_std": float(dY.std()) if dY.size else None}
    return out


def summarise(cfg, res: dict, an: dict) -> dict:
    """Summary of a shear run: the cell, the slip-event fits (β′), the friction averages, the momentum balance.

    Parameters
    ----------
    cfg : ShearConfig
        the validated config of the run.
    res : dict
        what :func:`simulate` returned (the cell and the recorded shear series).
    an : dict
        what :func:`analyse` returned.

    Returns
    -------
    dict
        written as ``summary.json`` by :func:`run_shear`.
    """
    cell = res["cell"]
    rec = res["shear"]
    fit = {k: dict(f) for k, f in an["fits"].items()}
    av = an["averages"]
    return {"n_free": cell.n_free, "n_wall": cell.N - cell.n_free, "Lx": cell.Lx, "plate_mass": cell.plate_mass,
            "W": cfg.plate.W, "k": cfg.plate.k, "v": cfg.plate.v, "dt": res["dt"], "steps": res["steps"],
            "pack_steps": res["pack_steps"], "shear_wall_s": res["wall_s"], "pack_wall_s": res["pack_wall_s"],
            "particle_steps_per_s": res["particle_steps_per_s"], "n_rebuilds": res["n_rebuilds"],
            "engine": res.get("engine", "serial"), "threads": res.get("threads", 1),
            "analysis_window": an["window"], "n_events": int(an["events"]["dF"].size),
            "threshold": an["events"]["threshold"],
            "n_events_from_stick": int(np.sum(an["events"]["from_stick"])),
            "stick_fraction": an["stick_fraction"],
            "stick_slip": bool(np.any(an["events"]["from_stick"])),
            "F_mean": av.get("F_mean"), "F_mean_sem": av.get("F_mean_sem"), "F_max_mean": av.get("F_max_mean"),
            "F_max_sem": av.get("F_max_sem"), "F_std": av.get("F_std"),
            "friction_coefficient": av.get("F_mean", float("nan")) / cfg.plate.W,
            "F_max_all_mean": av.get("F_max_all_mean"), "fits": fit, "fits_by_cutoff": an["fits_by_cutoff"],
            "momentum_balance": an["momentum_balance"], "dilatancy": an["dilatancy"],
            "max_overlap_over_diameter": float(np.max(rec["max_overlap"])) if rec["max_overlap"].size else None,
            "contacts_per_grain": float(np.mean(rec["n_contacts"])) / cell.n_free if rec["n_contacts"].size else None}


# ----------------------------------------------------------------------------- plots
def _fig(h=4.5, w=6.5, rows=1):
    """A figure of ``rows`` stacked axes (always a list) of the shear plots."""
    from ...io.plots import new_figure
    fig, axes = new_figure((w, h), rows)
    return fig, (axes if rows > 1 else [axes])


def save_fig(fig, path) -> None:
    """Write a matplotlib figure as a PNG at 130 dpi (atomically, through :func:`frictionfem.io.plots.save_png`)."""
    from ...io.plots import save_png
    save_png(fig, path, dpi=130)


def plot_friction(ax, rec, an, label=None, events=True):
    """F_fric(t) with the detected maxima (▲) and minima (▼) of the slip events."""
    t, F = rec["t"], rec["F_spring"]
    ax.plot(t, F, lw=0.7, label=label)
    if events:
        sel = rec["t"] >= an["window"][0]
        ts, Fs = t[sel], F[sel]
        ev = an["events"]
        if ev["i_start"].size:
            ax.plot(ts[ev["i_start"]], Fs[ev["i_start"]], "^", ms=3, color="C3", label="maximum before a slip")
            ax.plot(ts[ev["i_end"]], Fs[ev["i_end"]], "v", ms=3, color="C2", label="minimum after it")
        ax.axvline(an["window"][0], color="0.5", ls=":", lw=0.8)


def plot_pdf(ax, pdf, fit, label, color=None, marker="o"):
    """Log-binned P(S) (error bars: ln P ± 1/√count) and the ML power law, drawn over the fitted range and
    scaled by the fraction of the events in it."""
    m = pdf["count"] > 0
    if not m.any():
        return
    d = pdf["density"][m]
    q = 1.0 / np.sqrt(pdf["count"][m])              # Poisson error, drawn as ±1/√count in ln P (log axes)
    line = ax.errorbar(pdf["centre"][m], d, yerr=[d * (1 - np.exp(-q)), d * (np.exp(q) - 1)], fmt=marker, ms=4,
                       capsize=2, color=color, label=label)
    if fit.get("beta") is not None:
        b, s0 = fit["beta"], fit["s_min"]
        s1 = fit["s_max"] or pdf["edges"][-1]
        s = np.geomspace(s0, s1, 50)
        # normalised on the fitted range, scaled by the fraction of the events in it
        frac = fit["n"] / max(pdf["n"], 1)
        g = 1 - b
        Z = math.log(s1 / s0) if abs(g) < 1e-12 else (s1 ** g - s0 ** g) / g
        ax.plot(s, frac * s ** -b / Z, "-", lw=1, color=line[0].get_color())


def _plots(cfg, res, an, run_dir: Path) -> None:
    pdir = run_dir / "plots"
    pdir.mkdir(exist_ok=True)
    rec = res["shear"]
    fig, (a0, a1) = _fig(6.0, 8.0, 2)
    plot_friction(a0, rec, an)
    a0.set_ylabel(r"friction force $F_{fric} = k(vt - X)$")
    a0.set_title(f"k = {cfg.plate.k:g}, W = {cfg.plate.W:g}, v = {cfg.plate.v:g}: {an['events']['dF'].size} "
                 f"slip events (threshold {cfg.events.threshold:g} W)")
    if a0.get_legend_handles_labels()[0]:
        a0.legend(fontsize=8, loc="lower right")
    a0.grid(True, alpha=0.3)
    a1.plot(rec["t"], rec["Y"], lw=0.7, color="C1")
    a1.set_xlabel("time since the start of shear")
    a1.set_ylabel("plate height Y (dilatancy)")
    a1.grid(True, alpha=0.3)
    save_fig(fig, pdir / "friction.png")
    fig, (ax,) = _fig()
    for (name, lab, mk) in (("force", r"force drop $\Delta F$", "o"), ("displacement", r"plate slip $\Delta X$", "s")):
        f = an["fits"][name]
        txt = f" β′ = {f['beta']:.2f} ± {f['err']:.2f}" if f.get("beta") is not None else " (no fit)"
        plot_pdf(ax, an["pdfs"][name], f, lab + txt, marker=mk)
    if ax.lines or ax.containers:
        ax.set_xscale("log")
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no slip events", transform=ax.transAxes, ha="center")
    ax.set_xlabel("slip size S")
    ax.set_ylabel("P(S)")
    ax.set_title(f"{an['events']['dF'].size} events, log bins, ML power-law fits")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    save_fig(fig, pdir / "pdf.png")


# ----------------------------------------------------------------------------- run folder
def write_tables(run_dir: Path, rec: dict | None, an: dict) -> None:
    """Write ``series.csv`` (the recorded F_fric(t), plate position, …; when ``rec`` is given), ``events.csv`` (one row per slip event) and ``pdf.csv`` (the log-binned P(S) of each size measure) into ``run_dir``."""
    from ...io import rundir
    if rec is not None:
        rundir.write_csv_atomic(run_dir / "series.csv", rec)
    ev = an["events"]
    rundir.write_csv_atomic(run_dir / "events.csv",
                            {k: ev[k] for k in ("t_start", "duration", "F_max", "dF", "dX", "from_stick")})
    cols = {}
    for name, p in an["pdfs"].items():
        n = max(len(q["centre"]) for q in an["pdfs"].values())
        for k in ("centre", "density", "err", "count"):
            col = np.full(n, np.nan)
            col[:len(p[k])] = p[k]
            cols[f"{name}_{k}"] = col
    if cols and len(next(iter(cols.values()))):
        rundir.write_csv_atomic(run_dir / "pdf.csv", cols)


def run_shear(cfg, out: Path, force: bool = False, progress: bool = False) -> dict:
    """Simulate and analyse a validated config and write the run folder; returns the summary.

    The folder holds ``config.toml``, ``series.csv`` (F_fric(t) and the plate, when
    ``output.series``), ``events.csv``, ``pdf.csv``, the plots and ``summary.json``; simulation
    units (``docs/granular_shear.md``).

    ``cfg`` is a validated config; ``out``, ``force`` and ``progress`` are the runner contract that
    every model's command calls (:func:`frictionfem.cli_options.model_command`): the run folder,
    whether an existing non-empty one may be written into (else
    :class:`frictionfem.io.rundir.RunDirExists`), and a progress bar of the shear phase. Returns the
    summary written last as ``summary.json`` (:func:`summarise`: slip events, β′ fits, averages,
    momentum balance), with ``run_dir``.
    """
    from ...io import rundir
    run_dir = rundir.start_run(out, cfg.to_toml(), force=force)
    res = simulate(cfg, progress=progress)
    an = analyse(res["shear"], cfg, res["cell"].plate_mass)
    write_tables(run_dir, res["shear"] if cfg.output.series else None, an)
    s = summarise(cfg, res, an)
    s["run_dir"] = str(run_dir)
    if cfg.output.plots:
        _plots(cfg, res, an, run_dir)
    return rundir.finish_run(run_dir, s)
