"""GW against an exact boundary-element solution (tamaas) for the same self-affine surface.

    python studies/gw_vs_bem.py [--quick] [--n 256] [--seed 42] [--out runs/gw_vs_bem]

1. A self-affine Gaussian surface (tamaas ``Isopowerlaw2D``, Hurst 0.8, q0 = q1 = 4, q2 = n/4 on the
   unit square), scaled to rms slope |∇h|_rms = 1.
2. Its frictionless normal contact with a rigid flat (E* = 1) at mean pressures p by
   Polonsky–Keer–Rey BEM: the real contact area fraction A_r(p).
3. GW parameters of the same surface from its spectral moments m0, m2, m4 (profile moments,
   averaged over x and y) after Nayak (1971) / McCool (1986): bandwidth α = m0 m4/m2², summit
   density D = m4/(6π√3 m2), mean summit curvature κ_s = (8/3)√(m4/π) (R = 1/κ_s), summit-height
   variance σ_s² = (1 − 0.8968/α) m0.  GW A_r(p) follows from inverting W(d) = p.
4. Both curves are fitted at small load by A_r = κ p/(E* |∇h|_rms); the two κ, their ratio and the
   log-log slopes are written to ``gw_vs_bem.csv``/``summary.json`` and plotted.
GW and BEM are not expected to agree (GW ignores the elastic interaction of asperities and the
merging of contact patches); the ratio says by how much.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from frictionfem.asperity import junction  # noqa: E402


def make_surface(n: int, seed: int = 42, hurst: float = 0.8, q0: int = 4, q1: int = 4, q2: int | None = None):
    """Self-affine Gaussian surface on [0,1]² (n×n), rms slope 1 (tamaas spectral definition)."""
    import tamaas as tm
    sp = tm.Isopowerlaw2D()
    sp.q0, sp.q1, sp.q2, sp.hurst = q0, q1, (q2 if q2 is not None else n // 4), hurst
    gen = tm.SurfaceGeneratorFilter2D([n, n])
    gen.spectrum = sp
    gen.random_seed = seed
    h = np.array(gen.buildSurface(), dtype=float)
    h -= h.mean()
    return h / tm.Statistics2D.computeSpectralRMSSlope(h)


def spectral_moments(h: np.ndarray, L: float = 1.0):
    """Profile moments (m0, m2, m4) of a periodic n×n surface, averaged over the x and y directions."""
    n = h.shape[0]
    H = np.fft.fft2(h - h.mean()) / h.size
    P = np.abs(H) ** 2
    q = 2 * np.pi * np.fft.fftfreq(n, d=L / n)
    qx, qy = q[:, None], q[None, :]
    m0 = P.sum()
    m2 = 0.5 * (P * (qx ** 2 + qy ** 2)).sum()
    m4 = 0.5 * (P * (qx ** 4 + qy ** 4)).sum()
    return float(m0), float(m2), float(m4)


def gw_parameters(m0: float, m2: float, m4: float) -> dict:
    """Nayak/McCool GW parameters: summit density, mean summit curvature and radius, summit-height σ."""
    alpha = m0 * m4 / m2 ** 2
    density = m4 / (6 * math.pi * math.sqrt(3) * m2)
    kappa = 8.0 / 3.0 * math.sqrt(m4 / math.pi)
    sigma_s = math.sqrt(max(1 - 0.8968 / alpha, 0.0) * m0)
    return {"alpha": alpha, "density": density, "curvature": kappa, "R": 1 / kappa, "sigma_s": sigma_s,
            "rms_slope": math.sqrt(2 * m2)}


def bem_area(h: np.ndarray, loads, E_star: float = 1.0, tol: float = 1e-12):
    """Contact-area fraction under each mean pressure (tamaas Polonsky–Keer–Rey)."""
    import tamaas as tm
    tm.set_log_level(tm.LogLevel.warning)
    n = h.shape[0]
    model = tm.ModelFactory.createModel(tm.model_type.basic_2d, [1.0, 1.0], [n, n])
    model.E, model.nu = E_star, 0.0
    solver = tm.PolonskyKeerRey(model, h, tol)
    out = []
    for p in loads:
        solver.solve(float(p))
        out.append(tm.Statistics2D.contact(model.traction))
    return np.array(out)


def gw_area(loads, gwp: dict, E_star: float = 1.0):
    """GW contact-area fraction at mean pressures ``loads`` (shear strength irrelevant here)."""
    surf = junction.Surface("gaussian", gwp["sigma_s"], 0.0, N=gwp["density"])
    law = junction.hertz_law(gwp["R"], E_star)
    d = junction.separation_for_load(np.asarray(loads, float), surf, law)
    return junction.totals(d, surf, law)["A"], d / gwp["sigma_s"]


def kappa_fit(p, A, rms_slope, E_star=1.0):
    """Least-squares κ of A = κ p/(E* |∇h|_rms) through the origin."""
    x = np.asarray(p) / (E_star * rms_slope)
    return float(np.dot(x, A) / np.dot(x, x))


def loglog_slope(x, y):
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def compare(n: int = 128, seed: int = 42, loads=None, hurst: float = 0.8) -> dict:
    """Run BEM and GW on one surface; returns loads, both area curves, κ's, ratio, slopes, GW parameters."""
    t0 = time.perf_counter()
    h = make_surface(n, seed, hurst)
    gwp = gw_parameters(*spectral_moments(h))
    if loads is None:
        loads = np.geomspace(0.002, 0.02, 6)  # A_r ≲ 5 %: the small-load (linear) regime
    loads = np.asarray(loads, float)
    A_bem = bem_area(h, loads)
    t_bem = time.perf_counter() - t0
    A_gw, h_gw = gw_area(loads, gwp)
    k_bem = kappa_fit(loads, A_bem, gwp["rms_slope"])
    k_gw = kappa_fit(loads, A_gw, gwp["rms_slope"])
    return {"n": n, "seed": seed, "hurst": hurst, "loads": loads, "A_bem": A_bem, "A_gw": A_gw, "h_gw": h_gw,
            "kappa_bem": k_bem, "kappa_gw": k_gw, "ratio_gw_over_bem": k_gw / k_bem,
            "slope_bem": loglog_slope(loads, A_bem), "slope_gw": loglog_slope(loads, A_gw), "gw": gwp,
            "time_bem_s": t_bem, "time_total_s": time.perf_counter() - t0}


def bench_gw(n_sep: int = 10_000, repeat: int = 20) -> dict:
    """Wall time of the GW totals (A, W, F, mu) on n_sep separations (best of ``repeat``), both junction kinds."""
    out = {}
    d = np.linspace(0.0, 6.0, n_sep)
    surf = junction.Surface("gaussian", 1.0, 0.5)
    for kind in junction.JUNCTIONS:
        law = junction.hertz_law(junction=kind)
        best = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            junction.totals(d, surf, law)
            best = min(best, time.perf_counter() - t0)
        out[f"totals_{kind}_ms"] = best * 1e3
    law = junction.hertz_law()
    W = junction.totals(d[: n_sep // 2 + 1][1:], surf, law)["W"]
    t0 = time.perf_counter()
    junction.separation_for_load(W, surf, law)
    out[f"inverse_d_of_W_{W.size}_ms"] = (time.perf_counter() - t0) * 1e3
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="128² grid, 6 loads (< 60 s)")
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--out", type=Path, default=Path("runs/gw_vs_bem"))
    a = ap.parse_args(argv)
    n = 128 if a.quick else a.n
    loads = np.geomspace(0.002, 0.02, 6) if a.quick else np.geomspace(0.001, 0.05, 12)
    r = compare(n, a.seed, loads)
    from frictionfem.io import rundir
    a.out.mkdir(parents=True, exist_ok=True)
    g = r["gw"]["rms_slope"]
    rundir.write_csv_atomic(a.out / "gw_vs_bem.csv", {"p": r["loads"], "p_over_Estar_slope": r["loads"] / g,
                                                      "A_bem": r["A_bem"], "A_gw": r["A_gw"], "h_gw": r["h_gw"]})
    summ = {k: v for k, v in r.items() if k not in ("loads", "A_bem", "A_gw", "h_gw")}
    summ["bench_gw_10000_separations"] = bench_gw()
    rundir.write_json_atomic(a.out / "summary.json", summ)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = r["loads"] / g
    ax.loglog(x, r["A_bem"], "o-", label=f"BEM (tamaas), κ = {r['kappa_bem']:.3f}")
    ax.loglog(x, r["A_gw"], "s--", label=f"GW (Nayak/McCool parameters), κ = {r['kappa_gw']:.3f}")
    ax.set_xlabel(r"$p/(E^*|\nabla h|_{rms})$")
    ax.set_ylabel("contact area fraction $A_r/A_0$")
    ax.set_title(f"n = {n}, H = {r['hurst']}, seed {a.seed}: κ_GW/κ_BEM = {r['ratio_gw_over_bem']:.3f}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(a.out / "gw_vs_bem.png", dpi=150)
    print(json.dumps(rundir.to_jsonable(summ), indent=1))
    print(f"wrote {a.out}/gw_vs_bem.csv, gw_vs_bem.png, summary.json")
    return r


if __name__ == "__main__":
    main()
