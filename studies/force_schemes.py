"""The figure set of Schäfer, Dippel & Wolf, J. Phys. I France 6, 5–20 (1996), "Force schemes in
simulations of granular materials", from frictionfem.granular.

    python studies/force_schemes.py [--quick] [--out runs/force_schemes]

Cellulose-acetate spheres (R = 3 mm, m = 1.48e-4 kg, sphere inertia), the paper's parameters
(``forces.paper_laws()``, ``models/cellulose_acetate.toml``), Gear 5th order, Δt = t_n/100:

* ``fig2_en_vs_v.png``    e_n(v) for the five normal laws, v = 0.1–100 m/s, and t_n(v) against eq. (7)
* ``fig3_psi.png``        ψ_f(ψ_i), linear normal force + each tangential law with the paper's variations
* ``fig4_e_sin.png``      e(sin γ) for the same
* ``fig5_6_kk_cs.png``    Kuwabara–Kono + Cundall–Strack (k_s = 9.43e4 N/m) at |v| = 0.1, 1, 10 m/s
* ``fig7_detachment.png`` column of N grains on a wall: e_tot against t₀/t_n
* ``fig8_brake.png``      braking efficiency Δv_z/v at γ = 87.4° for t_n = 1e-5 s and 1e-4 s, with eq. (25)
* ``integrators.png``     e_n and t_n errors against Δt for Gear and velocity Verlet

and one CSV per figure plus ``summary.json`` (the key numbers and the timings).  There are no
experimental points: Foerster et al.'s data are not in the sources at hand.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.granular import forces as F, theory as T  # noqa: E402
from frictionfem.granular.impact.run import coulomb_threshold_fit  # noqa: E402
from frictionfem.granular.impact.model import (Grains, binary_impact, braking_efficiency, column_restitution,  # noqa: E402
                                         normal_sweep, oblique_sweep)
from frictionfem.io import rundir  # noqa: E402

LAWS = F.paper_laws()
GRAINS = Grains(LAWS.radius, LAWS.mass, "sphere")
MEFF = GRAINS.m_eff
LIN = LAWS.normal["linear"]
NORMAL_LABELS = {"linear": "linear spring-dashpot (2)", "hertz": "Hertz (6)", "hertz_damped": "Hertz + linear damping (8)",
                 "kuwabara_kono": "Kuwabara–Kono (9)", "walton_braun": "Walton–Braun (10)"}


def variations():
    """The tangential laws and parameter variations of the paper's Figs. 3–4 (μ = 0.25 unless varied)."""
    k = LIN.k
    return {
        "a": ("Coulomb (13), μ", [(f"{mu:g}", F.coulomb_law(mu)) for mu in (0.15, 0.25, 0.35)]),
        "b": ("viscous (14), γ_s [kg/s]", [(f"{g:g}", F.viscous_law(g)) for g in (1.0, 3.0, 20.0)]),
        "c": ("min(viscous, Coulomb) (15), γ_s [kg/s]", [(f"{g:g}", F.coulomb_viscous_law(0.25, g)) for g in (1.0, 3.0, 20.0)]),
        "d": ("Cundall–Strack (16), k_s/k_n", [(lab, F.cundall_strack_law(r * k, 0.25))
                                               for lab, r in (("1", 1.0), ("2/7", 2 / 7), ("1/5", 0.2))]),
        "e": ("Walton–Braun (20), k_s⁰/k_n", [(lab, F.walton_braun_tangential_law(r * k, 0.25))
                                              for lab, r in (("1", 1.0), ("2/3", 2 / 3), ("1/3", 1 / 3))]),
        "f": ("Brilliantov (22), ζ₀ [m]", [(f"{z:g}", F.brilliantov_law(0.25, z)) for z in (1e-8, 1e-7, 1e-9)]),
    }


# ----------------------------------------------------------------------------- computations
def normal_laws_vs_v(n_v):
    v = np.geomspace(0.1, 100.0, n_v)
    out = {"v": v}
    for name, law in LAWS.normal.items():
        out[name] = normal_sweep(law, v, GRAINS)
    hz = LAWS.normal["hertz"]
    out["hertz_tn_eq7"] = T.hertz_contact_time(hz.k, MEFF, v)
    return out


def oblique_all(n_psi, n_sin, v=1.0):
    psi = np.linspace(0.0, 4.0, n_psi)
    sg = np.unique(np.r_[psi / np.sqrt(1 + psi ** 2), np.linspace(0.0, 0.995, n_sin)])
    out = {}
    for key, (title, laws) in variations().items():
        out[key] = {"title": title, "curves": [(lab, oblique_sweep(LIN, law, sg, v, GRAINS)) for lab, law in laws]}
    return out


def kk_cs(n_psi, n_sin):
    """Figs. 5–6: Kuwabara–Kono (9) + Cundall–Strack (16) with the paper's k_s = 9.43e4 N/m."""
    kk = LAWS.normal["kuwabara_kono"]
    cs = F.cundall_strack_law(9.43e4, 0.25)
    psi = np.linspace(0.0, 4.0, n_psi)
    sg = np.unique(np.r_[psi / np.sqrt(1 + psi ** 2), np.linspace(0.0, 0.995, n_sin)])
    curves = [(v, oblique_sweep(kk, cs, sg, v, GRAINS)) for v in (0.1, 1.0, 10.0)]
    tn1 = binary_impact(kk, None, GRAINS, 1.0).t_n
    return {"curves": curves, "t_s_over_t_n_at_1": T.tangential_half_period(cs.k_s, MEFF) / tn1,
            "k_s_eq24_at_1": F.tangential_stiffness_for_period(tn1, MEFF)}


def detachment(Ns, ratios):
    out = {"t0_over_tn": np.asarray(ratios)}
    for N in Ns:
        rows = [column_restitution(LIN, GRAINS, N, 1.0, x) for x in ratios]
        out[N] = {"e_tot": np.array([r["e_tot"] for r in rows]), "ended": all(r["ended"] for r in rows)}
    return out


def brake(v):
    g_deg = math.degrees(math.asin(0.999))
    out = {"v": v, "gamma_deg": g_deg}
    for tn in (1e-5, 1e-4):
        law = F.linear_from_restitution(0.87, tn, MEFF)
        eff = np.array([braking_efficiency(law, F.coulomb_law(0.25), GRAINS, x, g_deg) for x in v])
        plateau = T.hard_sphere_braking_efficiency(0.87, 0.25, g_deg)
        # measured crossover: where the efficiency has fallen to half the hard-sphere plateau
        lv, le = np.log(v), np.log(eff)
        half = np.log(0.5 * plateau)
        i = np.where((le[:-1] >= half) & (le[1:] < half))[0]
        v_half = float(np.exp(np.interp(half, le[i[0]:i[0] + 2][::-1], lv[i[0]:i[0] + 2][::-1]))) if i.size else None
        # soft regime: Coulomb friction on the elastic force gives Δv_z ∝ 1/v (efficiency ∝ v^-2, the
        # paper's argument); the dashpot's impulse γ_n ∫ n dξ does not depend on v (efficiency ∝ v^-1)
        # and takes over at the highest velocities
        local = np.diff(le) / np.diff(lv)
        out[tn] = {"k_n": law.k, "efficiency": eff, "plateau": plateau, "v_half": v_half,
                   "v_b_eq25": T.brake_failure_velocity(GRAINS.radius, g_deg, law.k, MEFF),
                   "steepest_local_slope": float(local.min()), "last_local_slope": float(local[-1]),
                   "plateau_measured": float(eff[0])}
    return out


def integrator_errors(steps):
    en, tn = T.linear_restitution(LIN.k, LIN.gamma, MEFF), T.linear_contact_time(LIN.k, LIN.gamma, MEFF)
    hz = LAWS.normal["hertz"]
    out = {"steps": np.asarray(steps)}
    for scheme in ("gear5", "verlet"):
        rl = [binary_impact(LIN, None, GRAINS, 1.0, steps_per_tn=s, scheme=scheme) for s in steps]
        rh = [binary_impact(hz, None, GRAINS, 1.0, steps_per_tn=s, scheme=scheme) for s in steps]
        out[scheme] = {"e_n_err": np.array([abs(r.e_n / en - 1) for r in rl]),
                       "t_n_err": np.array([abs(r.t_n / tn - 1) for r in rl]),
                       "hertz_energy_err": np.array([abs(r.energy_f / r.energy_i - 1) for r in rh])}
    return out


def time_one_impact(n=200):
    cases = {"linear+coulomb, psi_i=0.5": (LIN, LAWS.tangential["coulomb"], 1.0, 0.5 / math.sqrt(1.25)),
             "hertz head-on, 100 m/s": (LAWS.normal["hertz"], None, 100.0, 0.0),
             "kuwabara_kono+cundall_strack": (LAWS.normal["kuwabara_kono"], F.cundall_strack_law(9.43e4, 0.25), 1.0, 0.5)}
    out = {}
    for name, (nl, tl, v, sg) in cases.items():
        binary_impact(nl, tl, GRAINS, v, sg)
        ts = []
        for _ in range(n):
            t = time.perf_counter()
            binary_impact(nl, tl, GRAINS, v, sg)
            ts.append(time.perf_counter() - t)
        out[name] = {"best_ms": 1e3 * min(ts), "median_ms": 1e3 * float(np.median(ts)), "repeats": n}
    return out


# ----------------------------------------------------------------------------- figures
def _figure(nrows=1, ncols=1, size=(6.0, 4.5)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


STYLES = (":", "--", "-.")


def plot_fig2(d, path):
    fig, ax = _figure(1, 2, (11.5, 4.5))
    a, b = ax[0]
    for (name, lab), mk in zip(NORMAL_LABELS.items(), "osD^v"):
        a.semilogx(d["v"], d[name]["e_n"], marker=mk, ms=3.5, lw=1, label=lab)
        b.loglog(d["v"], d[name]["t_n"], marker=mk, ms=3.5, lw=1, label=lab)
    b.loglog(d["v"], d["hertz_tn_eq7"], "k:", lw=1.5, label="eq. (7), exact coefficient")
    a.axhspan(0.85, 0.89, xmin=0, xmax=1, color="0.9", zorder=0)
    a.axvspan(0.29, 1.2, color="0.85", zorder=0, label="Foerster et al.: $e_n$ ≈ 0.87")
    a.set_xlabel("impact velocity $v_n^i$ [m/s]")
    a.set_ylabel("coefficient of normal restitution $e_n$")
    a.set_ylim(0.0, 1.02)
    a.set_title("(Fig. 2) $e_n(v)$")
    a.legend(fontsize=8, loc="lower left")
    b.set_xlabel("impact velocity $v_n^i$ [m/s]")
    b.set_ylabel("contact duration $t_n$ [s]")
    b.set_title(r"$t_n(v)$: Hertz family $\propto v^{-1/5}$")
    b.legend(fontsize=8)
    for x in (a, b):
        x.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=150)


def plot_oblique(d, path, kind):
    fig, ax = _figure(2, 3, (13.5, 8.0))
    for (key, panel), axis in zip(d.items(), ax.ravel()):
        for (lab, c), ls in zip(panel["curves"], STYLES):
            if kind == "psi":
                sel = c["psi_i"] <= 4.0 + 1e-9
                axis.plot(c["psi_i"][sel], c["psi_f"][sel], ls, lw=1.6, label=lab)
            else:
                axis.plot(c["sin_gamma"], c["e"], ls, lw=1.6, label=lab)
        if kind == "psi":
            axis.plot([0, 4], [0, 4], color="0.75", lw=0.8)
            axis.axhline(0, color="0.6", lw=0.8)
            axis.set_xlim(0, 4)
            axis.set_ylim(-1.05, 3.05)
            axis.set_xlabel(r"$\psi_i$")
            axis.set_ylabel(r"$\psi_f$")
        else:
            axis.set_xlim(0, 1)
            axis.set_ylim(0.55, 1.01)
            axis.set_xlabel(r"$\sin\gamma$")
            axis.set_ylabel("$e$")
        axis.set_title(f"({key}) {panel['title']}", fontsize=10)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    fig.suptitle(("(Fig. 3) $\\psi_f(\\psi_i)$" if kind == "psi" else "(Fig. 4) $e(\\sin\\gamma)$")
                 + ": linear spring-dashpot ($e_n$ = 0.87, $t_n$ = 1e-5 s), |v| = 1 m/s, spheres")
    fig.savefig(path, dpi=150)


def plot_kkcs(d, path):
    fig, ax = _figure(1, 2, (11.5, 4.5))
    a, b = ax[0]
    for (v, c), ls in zip(d["curves"], STYLES):
        sel = c["psi_i"] <= 4.0 + 1e-9
        a.plot(c["psi_i"][sel], c["psi_f"][sel], ls, lw=1.6, label=f"|v| = {v:g} m/s")
        b.plot(c["sin_gamma"], c["e"], ls, lw=1.6, label=f"|v| = {v:g} m/s")
    a.plot([0, 4], [0, 4], color="0.75", lw=0.8)
    a.axhline(0, color="0.6", lw=0.8)
    a.set_xlabel(r"$\psi_i$")
    a.set_ylabel(r"$\psi_f$")
    a.set_title(f"(Fig. 5) Kuwabara–Kono + Cundall–Strack, $k_s$ = 9.43e4 N/m "
                f"($t_s/t_n$ = {d['t_s_over_t_n_at_1']:.3f} at 1 m/s)", fontsize=9)
    b.set_xlabel(r"$\sin\gamma$")
    b.set_ylabel("$e$")
    b.set_title("(Fig. 6) $e(\\sin\\gamma)$, same laws", fontsize=10)
    for x in (a, b):
        x.grid(True, alpha=0.3)
        x.legend(fontsize=8)
    fig.savefig(path, dpi=150)


def plot_detachment(d, path, e_n):
    fig, ax = _figure()
    a = ax[0, 0]
    x = d["t0_over_tn"]
    for N, mk in zip([k for k in d if k != "t0_over_tn"], "osD^v"):
        line, = a.semilogx(x, d[N]["e_tot"], marker=mk, ms=3.5, lw=1, label=f"N = {N}")
        a.axvline(1.0 / N, color=line.get_color(), lw=0.8, ls=":")
    a.axhline(e_n, color="k", ls="--", lw=1, label=f"binary $e_n$ = {e_n:.2f}")
    a.set_xlabel("$t_0/t_n$ ($t_0 = s_0/v_0$; dotted: $t_0/t_n = 1/N$)")
    a.set_ylabel(r"column restitution $e_{tot} = (\sum v_f^2/\sum v_i^2)^{1/2}$")
    a.set_title("detachment effect: a column of N grains hits a wall", fontsize=10)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)
    fig.savefig(path, dpi=150)


def plot_brake(d, path):
    fig, ax = _figure()
    a = ax[0, 0]
    for tn, ls in ((1e-5, ":"), (1e-4, "--")):
        r = d[tn]
        line, = a.loglog(d["v"], r["efficiency"], ls, marker="o", ms=3, lw=1.4,
                         label=f"$t_n$ = {tn:g} s: eq. (25) $v_b$ = {r['v_b_eq25']:.3g} m/s, half-plateau at "
                               f"{r['v_half']:.3g} m/s")
        a.axvline(r["v_b_eq25"], color=line.get_color(), lw=0.8)
    a.axhline(d[1e-5]["plateau"], color="0.5", lw=0.8, label="hard-sphere limit $(1+e_n)\\cos\\gamma(\\cos\\gamma+\\mu\\sin\\gamma)$")
    a.set_xlabel("initial relative velocity $v$ [m/s]")
    a.set_ylabel(r"braking efficiency $\Delta v_z/v$")
    a.set_title(f"brake failure, γ = {d['gamma_deg']:.1f}° (sin γ = 0.999), Coulomb μ = 0.25", fontsize=10)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7, loc="lower left")
    fig.savefig(path, dpi=150)


def plot_integrators(d, path):
    fig, ax = _figure()
    a = ax[0, 0]
    s = d["steps"]
    for scheme, mk in (("gear5", "o"), ("verlet", "s")):
        a.loglog(s, np.maximum(d[scheme]["e_n_err"], 1e-16), "-", marker=mk, label=f"{scheme}: linear, |Δe_n/e_n|")
        a.loglog(s, np.maximum(d[scheme]["t_n_err"], 1e-16), "--", marker=mk, label=f"{scheme}: linear, |Δt_n/t_n|")
        a.loglog(s, np.maximum(d[scheme]["hertz_energy_err"], 1e-16), ":", marker=mk,
                 label=f"{scheme}: Hertz, |ΔE/E|")
    a.axvline(100, color="0.6", lw=0.8)
    a.set_xlabel(r"steps per contact time $t_n/\Delta t$")
    a.set_ylabel("relative error against the closed form")
    a.set_title("binary impact, 1 m/s: Gear 5th order vs velocity Verlet", fontsize=10)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    fig.savefig(path, dpi=150)


# ----------------------------------------------------------------------------- tables
def _long_oblique(d, extra_key="law"):
    cols = {k: [] for k in ("panel", "label", "sin_gamma", "psi_i", "psi_f", "e_t", "e", "e_n", "t_n")}
    for key, panel in d.items():
        for lab, c in panel["curves"]:
            n = c["sin_gamma"].size
            cols["panel"] += [key] * n
            cols["label"] += [lab] * n
            for k in ("sin_gamma", "psi_i", "psi_f", "e_t", "e", "e_n", "t_n"):
                cols[k] += list(c[k])
    return cols


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="few points per curve (CI, ~10 s)")
    ap.add_argument("--out", type=Path, default=Path("runs/force_schemes"))
    a = ap.parse_args(argv)
    q = a.quick
    t_start = time.perf_counter()
    a.out.mkdir(parents=True, exist_ok=True)
    tm = {}

    t = time.perf_counter()
    f2 = normal_laws_vs_v(8 if q else 31)
    tm["fig2_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ob = oblique_all(9 if q else 41, 6 if q else 31)
    tm["fig3_4_s"] = time.perf_counter() - t
    t = time.perf_counter()
    kc = kk_cs(9 if q else 41, 6 if q else 31)
    tm["fig5_6_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ratios = np.geomspace(1e-3, 1e2, 6 if q else 26)
    dt_ = detachment((2, 5) if q else (2, 5, 10, 20), ratios)
    tm["fig7_s"] = time.perf_counter() - t
    t = time.perf_counter()
    bk = brake(np.geomspace(0.1, 1000.0, 10 if q else 41))
    tm["fig8_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ie = integrator_errors((10, 25, 100, 400) if q else (10, 16, 25, 40, 63, 100, 160, 250, 400, 630, 1000))
    tm["integrators_s"] = time.perf_counter() - t
    t = time.perf_counter()
    timing = time_one_impact(20 if q else 200)
    tm["one_impact_timing_s"] = time.perf_counter() - t

    t = time.perf_counter()
    plot_fig2(f2, a.out / "fig2_en_vs_v.png")
    plot_oblique(ob, a.out / "fig3_psi.png", "psi")
    plot_oblique(ob, a.out / "fig4_e_sin.png", "e")
    plot_kkcs(kc, a.out / "fig5_6_kk_cs.png")
    plot_detachment(dt_, a.out / "fig7_detachment.png", T.linear_restitution(LIN.k, LIN.gamma, MEFF))
    plot_brake(bk, a.out / "fig8_brake.png")
    plot_integrators(ie, a.out / "integrators.png")
    tm["plots_s"] = time.perf_counter() - t

    # tables
    cols = {"v": f2["v"], "hertz_t_n_eq7": f2["hertz_tn_eq7"]}
    for name in LAWS.normal:
        cols[f"{name}_e_n"] = f2[name]["e_n"]
        cols[f"{name}_t_n"] = f2[name]["t_n"]
        cols[f"{name}_xi_max"] = f2[name]["xi_max"]
    rundir.write_csv_atomic(a.out / "fig2_en_vs_v.csv", cols)
    rundir.write_csv_atomic(a.out / "fig3_4_oblique.csv", _long_oblique(ob))
    rundir.write_csv_atomic(a.out / "fig5_6_kk_cs.csv",
                            _long_oblique({"kk_cs": {"curves": [(f"{v:g}", c) for v, c in kc["curves"]]}}))
    cols = {"t0_over_tn": ratios}
    for N in [k for k in dt_ if k != "t0_over_tn"]:
        cols[f"e_tot_N{N}"] = dt_[N]["e_tot"]
    rundir.write_csv_atomic(a.out / "fig7_detachment.csv", cols)
    rundir.write_csv_atomic(a.out / "fig8_brake.csv", {"v": bk["v"], "efficiency_tn_1e-5": bk[1e-5]["efficiency"],
                                                       "efficiency_tn_1e-4": bk[1e-4]["efficiency"]})
    cols = {"steps_per_tn": ie["steps"]}
    for scheme in ("gear5", "verlet"):
        for k, v in ie[scheme].items():
            cols[f"{scheme}_{k}"] = v
    rundir.write_csv_atomic(a.out / "integrators.csv", cols)

    # key numbers
    v = f2["v"]
    kk = f2["kuwabara_kono"]
    hz = f2["hertz"]
    summ = {
        "normal": {
            "linear_e_n_max_rel_err": float(np.max(np.abs(f2["linear"]["e_n"] / T.linear_restitution(LIN.k, LIN.gamma, MEFF) - 1))),
            "linear_t_n_max_rel_err": float(np.max(np.abs(f2["linear"]["t_n"] / T.linear_contact_time(LIN.k, LIN.gamma, MEFF) - 1))),
            "hertz_e_n_max_abs_err": float(np.max(np.abs(hz["e_n"] - 1))),
            "hertz_t_n_max_rel_err_eq7": float(np.max(np.abs(hz["t_n"] / f2["hertz_tn_eq7"] - 1))),
            "hertz_t_n_slope": float(np.polyfit(np.log(v), np.log(hz["t_n"]), 1)[0]),
            "hertz_t_n_at_100": float(hz["t_n"][-1]),
            "kuwabara_kono_slope_1_minus_e_n": float(np.polyfit(np.log(v), np.log(1 - kk["e_n"]), 1)[0]),
            "e_n_at_0.1_1_10_100": {name: [float(np.interp(np.log(x), np.log(v), f2[name]["e_n"])) for x in (0.1, 1, 10, 100)]
                                    for name in LAWS.normal},
            "hertz_damped_increasing": bool(np.all(np.diff(f2["hertz_damped"]["e_n"]) > 0)),
            "walton_braun_max_rel_err": float(np.max(np.abs(f2["walton_braun"]["e_n"] / np.array(
                [T.walton_braun_restitution(LIN.k, LIN.k, 2e5, MEFF, x) for x in v]) - 1))),
        },
        "oblique": {},
        "kk_cs": {"t_s_over_t_n_at_1": kc["t_s_over_t_n_at_1"], "k_s_eq24_for_ts_eq_tn_at_1": kc["k_s_eq24_at_1"]},
        "detachment": {str(N): {"e_tot_min_ratio": float(dt_[N]["e_tot"][0]), "e_tot_max_ratio": float(dt_[N]["e_tot"][-1]),
                                "all_ended": dt_[N]["ended"]} for N in dt_ if N != "t0_over_tn"},
        "brake": {str(tn): {k: bk[tn][k] for k in ("k_n", "plateau", "plateau_measured", "v_half", "v_b_eq25",
                                                   "steepest_local_slope", "last_local_slope")}
                  for tn in (1e-5, 1e-4)},
        "integrators_at_100_steps": {s: {k: float(np.interp(100, ie["steps"], val)) for k, val in ie[s].items()}
                                     for s in ("gear5", "verlet")},
        "one_impact": timing,
    }
    ratio = T.linear_abs_normal_impulse(LIN.k, LIN.gamma, MEFF, 1.0) / MEFF
    for lab, c in ob["a"]["curves"]:
        sel = np.isfinite(c["psi_f"]) & (c["psi_i"] <= 4.0 + 1e-9)
        slope, ps = coulomb_threshold_fit(c["psi_i"][sel], c["psi_f"][sel])
        summ["oblique"][f"coulomb_mu_{lab}"] = {"sliding_slope": slope, "threshold_fit": ps,
                                                "threshold_closed_form": T.coulomb_threshold(float(lab), ratio),
                                                "max_abs_psi_f_rolling": float(np.max(np.abs(c["psi_f"][sel & (c["psi_i"] < 0.95 * ps)])))}
    for lab, c in ob["b"]["curves"]:
        summ["oblique"][f"viscous_gamma_{lab}"] = {
            "e_t_range": [float(np.nanmin(c["e_t"])), float(np.nanmax(c["e_t"]))],
            "e_t_closed_form": T.viscous_tangential_restitution(float(lab), T.linear_contact_time(LIN.k, LIN.gamma, MEFF), MEFF)}
    for key in ("d", "e", "f"):
        for lab, c in ob[key]["curves"]:
            # end of the reversal region (e_t < 0): the last upward zero crossing of ψ_f(ψ_i), interpolated
            sel = np.isfinite(c["psi_f"]) & (c["psi_i"] > 0)
            p, f = c["psi_i"][sel], c["psi_f"][sel]
            up = np.where((f[:-1] < 0) & (f[1:] >= 0))[0]
            summ["oblique"][f"{key}_{lab}_reversal_ends_at_psi_i"] = (
                float(p[up[-1]] - f[up[-1]] * (p[up[-1] + 1] - p[up[-1]]) / (f[up[-1] + 1] - f[up[-1]])) if up.size else None)
    tm["total_s"] = time.perf_counter() - t_start
    summ["timing_s"] = tm
    rundir.write_json_atomic(a.out / "summary.json", summ)
    print(json.dumps(rundir.to_jsonable(summ), indent=1))
    print(f"wrote {a.out}: fig2_en_vs_v, fig3_psi, fig4_e_sin, fig5_6_kk_cs, fig7_detachment, fig8_brake, integrators "
          f"(.png/.csv), summary.json in {tm['total_s']:.1f} s")
    return summ


if __name__ == "__main__":
    main()
