"""Does a cap on the step, in time units, make the adaptive integrator converged?

``solver.resolve_fronts`` caps every step at dt_front, a quarter of one element's shear-wave
transit time, so its steps shrink with the mesh.  At H/40 a cap four times longer kept μ_M, at
H/20 not even 1.5 dt_front did (docs/results/speed_accuracy.md, "The time step asked in distribution").  This study asks
whether what matters is a step length in time units instead, one ``solver.dt_max`` for every mesh.

For each case (mesh, P_ext, L/H, bulk slips; the reference model otherwise) it runs

* ``half``: ``solver.front_steps = 0.5``, every step at most dt_front/2 — the reference
  (Δt ≤ dt_front/2; adaptive below it, because a fixed step can leave the stick/slip solve without a
  solution: fixed Δt = 0.01 does at H/20, P_ext = 0.012);
* ``rf``: ``solver.resolve_fronts = true`` (Δt ≤ dt_front).  At H/40 it is the reference instead of
  ``half`` (three cycles of ``half`` there are ≈ 355 k steps): it equals fixed Δt = dt_front/2 and
  dt_front/4 on the first slip (docs/results/speed_accuracy.md, "Accuracy");
* ``cap_X``: the adaptive default with ``solver.dt_max = X`` (no step longer than X), for every X of
  ``--caps``;
* ``default``: the adaptive default,

and reports per bulk-slip cycle μ_M and its relative difference from the reference, μ_M_steady
(the mean over the cycles after the first), the steps and the wall time.  The bar is 1 % on every
cycle.  Later cycles are sensitive: round-off alone moved the third cycle of the reference run by
0.7 % (docs/results/speed_accuracy.md), so a later cycle off by a little more than 1 % is not by
itself a bias of the step (an ensemble tells: ``studies/dt_convergence.py --ensemble``).

Every run is a normal run folder ``<out>/<case>/<setting>/``.  A folder that holds a finished run
of the same configuration is reused (so the study resumes); an interrupted one (no summary) is run
again; one with a different configuration is refused unless ``--force``.

Usage::

    python studies/step_cap.py [--cases h40_P0.006,h20_P0.012] [--caps 0.041,0.03] [--jobs 2] [--out runs/step_cap]
    python studies/step_cap.py --quick            # CI size: L/H = 2, H/10, one bulk slip
    python studies/step_cap.py --report           # the table and figure from the finished runs only

Writes ``step_cap.json``, ``step_cap.md`` (the table) and ``step_cap.png`` (every cycle's difference
from the reference against the steps, one panel per case) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]
# name: (mesh.element_size, loading.P_ext, geometry.L, loading.n_slip_events, reference setting)
CASES = {
    "h40_P0.006": (0.025, 0.006, 4.0, 3, "rf"),
    "h20_P0.006": (0.05, 0.006, 4.0, 3, "half"),
    "h20_P0.003": (0.05, 0.003, 4.0, 3, "half"),
    "h20_P0.012": (0.05, 0.012, 4.0, 3, "half"),
    "h20_P0.03": (0.05, 0.03, 4.0, 3, "half"),
    "h20_L8_P0.006": (0.05, 0.006, 8.0, 3, "half"),
}
QUICK_CASES = {"h10_L2_P0.006": (0.1, 0.006, 2.0, 1, "half")}
DEFAULT_CAPS = (0.041, 0.03)
TOL = 0.01          # the bar on every cycle


def settings(caps, reference="half") -> dict[str, list[str]]:
    """Setting name → its config overrides: dt_front/2 (unless the reference is rf), rf, one per cap,
    the default."""
    out = {"half": ["solver.front_steps=0.5"]} if reference == "half" else {}
    out["rf"] = ["solver.resolve_fronts=true"]
    for c in caps:
        out[f"cap_{c:g}"] = [f"solver.dt_max={c!r}"]
    out["default"] = []
    return out


def case_sets(case) -> list[str]:
    es, P, L, slips = case[:4]
    return [f"mesh.element_size={es!r}", f"loading.P_ext={P!r}", f"geometry.L={L!r}",
            f"loading.n_slip_events={slips}"]


def run_one(case_name: str, case, setting: str, sets: list[str], out: Path, force: bool) -> dict:
    """One run into ``out/case/setting`` (reused when finished with the same config)."""
    from frictionfem import load_config, simulate
    cfg = load_config(MODEL, QUIET + case_sets(case) + sets)
    folder = out / case_name / setting
    summ = folder / "summary.json"
    if summ.exists() and (folder / "config.toml").read_text() == cfg.to_toml():
        s = json.loads(summ.read_text())
        reused = True
    else:
        again = folder.exists() and not summ.exists()       # an interrupted run of this study
        res = simulate(cfg, out=folder, force=force or again)
        s = res.summary
        reused = False
    return {"case": case_name, "setting": setting, "mu_M": [float(m) for m in s["mu_M"]],
            "mu_M_steady": s.get("mu_M_steady"), "n_steps": int(s["n_steps"]), "wall_s": float(s["wall_time_s"]),
            "stop_reason": s["stop_reason"], "ndof": int(s["ndof"]), "reused": reused}


def compare(rows: list[dict], cases: dict) -> list[dict]:
    """Add, to every row, the relative difference of each cycle's μ_M from the case's reference run,
    the largest one, the step ratio to it and whether every cycle is within TOL."""
    ref = {r["case"]: r for r in rows if r["setting"] == cases[r["case"]][4]}
    for r in rows:
        r["reference"] = cases[r["case"]][4]
        f = ref.get(r["case"])
        if f is None:
            continue
        n = min(len(f["mu_M"]), len(r["mu_M"]))
        d = [r["mu_M"][i] / f["mu_M"][i] - 1.0 for i in range(n)]
        r["rel_diff"] = d
        r["max_abs_rel_diff"] = max((abs(x) for x in d), default=math.nan)
        r["first_within"] = bool(d) and abs(d[0]) <= TOL
        r["all_within"] = bool(d) and n == len(f["mu_M"]) and all(abs(x) <= TOL for x in d)
        r["steps_over_ref"] = r["n_steps"] / f["n_steps"]
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| case | setting | μ_M per cycle | against the reference (%) | μ_M_steady | steps | steps / reference | wall (s) | every cycle within 1 % |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mus = " / ".join(f"{m:.4f}" for m in r["mu_M"])
        is_ref = r["setting"] == r.get("reference")
        d = "reference" if is_ref else " / ".join(f"{100 * x:+.2f}" for x in r.get("rel_diff", []))
        st = r["mu_M_steady"]
        steady = f"{st:.4f}" if isinstance(st, float) and math.isfinite(st) else "–"
        ok = "" if is_ref else ("yes" if r.get("all_within") else "no")
        lines.append(f"| {r['case']} | {r['setting']} | {mus} | {d} | {steady} | {r['n_steps']} | "
                     f"{r.get('steps_over_ref', math.nan):.2f} | {r['wall_s']:.0f} | {ok} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter
    from frictionfem.io.plots import save_png
    cases = list(dict.fromkeys(r["case"] for r in rows))
    names = list(dict.fromkeys(r["setting"] for r in rows))
    colour = {n: f"C{i}" for i, n in enumerate(names)}
    ncol = min(3, len(cases))
    nrow = math.ceil(len(cases) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(6.4, 4.6 * ncol), 3.6 * nrow + 0.6), squeeze=False)
    marks = ["o", "s", "^", "D", "v", "P"]
    for ax, c in zip(axes.flat, cases):
        ax.axhspan(-100 * TOL, 100 * TOL, color="0.9")
        ax.axhline(0.0, color="k", lw=0.8)
        f = next((r for r in rows if r["case"] == c and r["setting"] == r["reference"]), None)
        for r in rows:
            if r["case"] != c or r["setting"] == r["reference"] or "rel_diff" not in r:
                continue
            col = colour[r["setting"]]
            for i, d in enumerate(r["rel_diff"]):
                ax.plot(r["n_steps"], 100 * d, marks[i % len(marks)], ms=7, mfc=col if i == 0 else "none", mec=col)
        lo, hi = ax.get_ylim()
        ax.set_ylim(min(lo, -2.0), max(hi, 2.0))
        if f is not None:
            ax.axvline(f["n_steps"], color=colour[f["setting"]], ls="--", lw=1)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ref = "Δt ≤ dt_front/2" if f and f["setting"] == "half" else "rf"
        ax.set_title(f"{c} (reference: {ref}, dashed)", fontsize=10)
        ax.set_xlabel("accepted steps")
        ax.set_ylabel("μ_M against the reference (%)")
    handles = [plt.Line2D([], [], ls="", marker="s", mfc=colour[n], mec=colour[n], label=n) for n in names]
    handles += [plt.Line2D([], [], ls="", marker="o", mfc="0.3", mec="0.3", label="first cycle (filled)"),
                plt.Line2D([], [], ls="", marker="s", mfc="none", mec="0.3", label="2nd cycle"),
                plt.Line2D([], [], ls="", marker="^", mfc="none", mec="0.3", label="3rd cycle"),
                plt.Rectangle((0, 0), 1, 1, color="0.9", label="±1 %")]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 9), fontsize=8, frameon=False)
    for ax in list(axes.flat)[len(cases):]:
        ax.set_visible(False)
    fig.suptitle("μ_M of each cycle against the reference: rf, step caps (solver.dt_max) and the default",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_png(fig, path)


def parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 epilog="Cases: " + ", ".join(CASES) + "; --quick: " + ", ".join(QUICK_CASES))
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of the cases (default all)")
    ap.add_argument("--caps", default=",".join(f"{c:g}" for c in DEFAULT_CAPS),
                    help="comma-separated step caps solver.dt_max, each > 0 (default 0.041,0.03)")
    ap.add_argument("--jobs", type=int, default=1, help="runs in parallel (joblib), >= 1")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "step_cap", help="output folder")
    ap.add_argument("--force", action="store_true", help="replace run folders of a different configuration")
    ap.add_argument("--quick", action="store_true", help="CI size: L/H = 2, H/10, one bulk slip, cap 0.03")
    ap.add_argument("--report", action="store_true",
                    help="run nothing: the table and figure from the finished runs in --out (missing ones are listed)")
    a = ap.parse_args(argv)
    known = QUICK_CASES if a.quick else CASES
    names = list(known) if a.quick else [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in names if c not in known]
    if bad or not names:
        ap.error(f"--cases: unknown {bad or 'none given'}; allowed: {', '.join(known)}")
    try:
        caps = [float(c) for c in (["0.03"] if a.quick else a.caps.split(","))]
    except ValueError:
        ap.error(f"--caps: not a comma-separated list of numbers: {a.caps!r}")
    if not caps or any(not (c > 0 and math.isfinite(c)) for c in caps):
        ap.error(f"--caps: every cap must be a number > 0, got {a.caps!r}")
    if a.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {a.jobs}")
    return a, {c: known[c] for c in names}, caps


def main(argv=None) -> list[dict]:
    a, cases, caps = parse(argv)
    from joblib import Parallel, delayed
    from frictionfem.io.rundir import write_json_atomic, write_text_atomic
    jobs = [(cn, c, sn, ss) for cn, c in cases.items() for sn, ss in settings(caps, c[4]).items()]
    # refuse a foreign run folder before any compute
    from frictionfem import load_config
    for cn, c, sn, ss in jobs:
        folder = a.out / cn / sn
        cfg_file = folder / "config.toml"
        if cfg_file.exists() and not a.force and (folder / "summary.json").exists():
            if cfg_file.read_text() != load_config(MODEL, QUIET + case_sets(c) + ss).to_toml():
                print(f"error: {folder} holds a run of another configuration; use --force to replace it",
                      file=sys.stderr)
                sys.exit(2)
    if a.report:
        done = [j for j in jobs if (a.out / j[0] / j[2] / "summary.json").exists()]
        for cn, _, sn, _ in jobs:
            if (cn, sn) not in {(d[0], d[2]) for d in done}:
                print(f"not run yet: {cn}/{sn}")
        if not done:
            print(f"error: no finished run in {a.out}", file=sys.stderr)
            sys.exit(2)
        jobs = done
    a.out.mkdir(parents=True, exist_ok=True)
    rows = Parallel(n_jobs=a.jobs, verbose=10 if a.jobs > 1 else 0)(
        delayed(run_one)(cn, c, sn, ss, a.out, a.force) for cn, c, sn, ss in jobs)
    rows = compare(rows, cases)
    write_json_atomic(a.out / "step_cap.json", {"tol": TOL, "caps": caps, "cases": cases, "rows": rows})
    md = table(rows)
    write_text_atomic(a.out / "step_cap.md", md)
    figure(rows, a.out / "step_cap.png")
    print(md)
    print(f"wrote {a.out / 'step_cap.json'}, step_cap.md, step_cap.png")
    return rows


if __name__ == "__main__":
    main()
