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
* ``default``: the adaptive controller alone (``solver.accuracy = "survey"``),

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

**In distribution** (``--ensemble N``).  One run against one run cannot tell a bias of the step from
the branch a bulk slip happens to take, so each setting of each case of :data:`ENSEMBLE_CASES` is run
as an ensemble of N members (the top pressure per node perturbed by (1 + EPS·ξ), member i seeded
with i, as ``frictionfem run --ensemble N``), each to ≥ 4 bulk slips, and judged by

* the first cycle: the ensemble means agree with the reference's within 1 %;
* the later cycles: every after-slip cycle of every member pooled; the setting passes when
  |Δ mean| ≤ max(1 % of the reference mean, 2·√(SE₁² + SE₂²)).

Each member is a run folder ``<out>/<case>/<setting>/member_<i>`` (reused when finished, so the
study resumes), and every finished member is a row of ``<out>/accuracy_ensembles.csv``.  With
``--results CSV`` nothing runs: the table (``accuracy_criterion.md``) and the figure
(``accuracy_criterion.png``) are drawn from the rows of that file, for instance the committed
``docs/results/data/accuracy_ensembles.csv``; the runs still missing are listed.

    python studies/step_cap.py --ensemble 4 --jobs 2 --out runs/accuracy
    python studies/step_cap.py --results docs/results/data/accuracy_ensembles.csv --out runs/accuracy
    python studies/step_cap.py --ensemble 2 --quick   # CI size: H/10, L/H = 2, two members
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
#: every setting of this study is named in full: the adaptive controller alone on the uniform mesh,
#: plus what the setting adds (so the rule of solver.accuracy = "converged" adds nothing)
SURVEY = ["solver.accuracy=survey", "mesh.z_growth=1.0"]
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
    out = {"half": SURVEY + ["solver.front_steps=0.5"]} if reference == "half" else {}
    out["rf"] = SURVEY + ["solver.resolve_fronts=true"]
    for c in caps:
        out[f"cap_{c:g}"] = SURVEY + [f"solver.dt_max={c!r}"]
    out["default"] = list(SURVEY)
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


# ---------------------------------------------------------------------------
# in distribution: ensembles per setting and the criterion
# ---------------------------------------------------------------------------

#: the settings of the ensemble study: name -> overrides.  "survey" is the adaptive controller with
#: no cap; "half" (Δt ≤ dt_front/2) and "rf" (Δt ≤ dt_front) are references; "graded_fs5" is the
#: H/40 row of the converged rule (the graded mesh with a cap of 5 dt_front), "graded_fs4" the same
#: mesh with 4 dt_front (docs/results/speed_accuracy.md, "A mesh graded in height").
ENSEMBLE_SETTINGS = {
    "half": SURVEY + ["solver.front_steps=0.5"],
    "rf": SURVEY + ["solver.resolve_fronts=true"],
    "cap_0.03": SURVEY + ["solver.dt_max=0.03"],
    "graded_fs4": SURVEY + ["mesh.z_growth=1.3", "mesh.z_fine=0.2", "mesh.max_aspect=8.0", "solver.front_steps=4.0"],
    "graded_fs5": SURVEY + ["mesh.z_growth=1.3", "mesh.z_fine=0.2", "mesh.max_aspect=8.0", "solver.front_steps=5.0"],
    "graded_half": SURVEY + ["mesh.z_growth=1.3", "mesh.z_fine=0.2", "mesh.max_aspect=8.0", "solver.front_steps=0.5"],
    "survey": list(SURVEY),
}
#: name: (mesh.element_size, loading.P_ext, geometry.L, bulk slips, reference, other settings).
#: At H/40 the reference is Δt ≤ dt_front/2 on the graded mesh of the converged rule ("graded_half"),
#: so that it judges the time step of the default: four members of four cycles at dt_front/2 on the
#: uniform mesh are ≈ 1.9 M steps of a 2.4× larger factor.  The graded mesh against the uniform one is
#: the rf setting (uniform, Δt ≤ dt_front; on the first slip equal to fixed Δt = dt_front/2 and /4).
ENSEMBLE_CASES = {
    "h40_P0.006": (0.025, 0.006, 4.0, 4, "graded_half", ("graded_fs5", "graded_fs4", "survey", "rf")),
    "h20_P0.003": (0.05, 0.003, 4.0, 4, "half", ("cap_0.03", "survey")),
    "h20_P0.006": (0.05, 0.006, 4.0, 4, "half", ("cap_0.03", "survey")),
    "h20_P0.012": (0.05, 0.012, 4.0, 4, "half", ("cap_0.03", "survey")),
    "h10_P0.006": (0.1, 0.006, 4.0, 4, "half", ("survey",)),
    "h10_L8_P0.006": (0.1, 0.006, 8.0, 4, "half", ("survey",)),
}
QUICK_ENSEMBLE_CASES = {"h10_L2_P0.006": (0.1, 0.006, 2.0, 2, "half", ("survey",))}
#: recording only (the bulk-slip cycles are tracked at every step whatever is recorded)
ENSEMBLE_QUIET = QUIET + ["output.history_every=20", "output.xt_every=5", "loading.U_max=1.0"]
ENSEMBLE_COLUMNS = ("case", "setting", "member", "seed", "eps", "element_size", "P_ext", "L", "mu_M",
                    "n_slip_events", "n_steps", "wall_s", "ndof", "stop_reason")


def ensemble_config(case, setting: str):
    from frictionfem import load_config
    return load_config(MODEL, ENSEMBLE_QUIET + case_sets(case) + ENSEMBLE_SETTINGS[setting])


def run_member(case_name: str, case, setting: str, member: int, eps: float, out: Path, force: bool) -> dict:
    """One ensemble member into ``out/case/setting/member_<i>`` (reused when finished with the same
    config); returns its row of :data:`ENSEMBLE_COLUMNS` (``mu_M``: the list of cycles)."""
    from frictionfem.block.run import simulate
    cfg = ensemble_config(case, setting)
    folder = out / case_name / setting / f"member_{member:03d}"
    summ = folder / "summary.json"
    if summ.exists() and (folder / "config.toml").read_text() == cfg.to_toml():
        s = json.loads(summ.read_text())
    else:
        again = folder.exists() and not summ.exists()
        s = simulate(cfg, out=folder, force=force or again, perturbation={"eps": eps, "seed": member}).summary
    return {"case": case_name, "setting": setting, "member": member, "seed": member, "eps": eps,
            "element_size": case[0], "P_ext": case[1], "L": case[2],
            "mu_M": [float(m) for m in s["mu_M"]], "n_slip_events": int(s["n_slip_events"]),
            "n_steps": int(s["n_steps"]), "wall_s": float(s["wall_time_s"]), "ndof": int(s["ndof"]),
            "stop_reason": s["stop_reason"]}


def read_rows(path: Path) -> list[dict]:
    import csv
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["mu_M"] = [float(x) for x in r["mu_M"].split(";") if x]
        for k in ("member", "seed", "n_slip_events", "n_steps", "ndof"):
            r[k] = int(r[k])
        for k in ("eps", "element_size", "P_ext", "L", "wall_s"):
            r[k] = float(r[k])
    return rows


def write_rows(path: Path, rows: list[dict]) -> Path:
    from frictionfem.io.rundir import write_csv_atomic
    rows = sorted(rows, key=lambda r: (r["case"], r["setting"], r["member"]))
    cols = {k: [r[k] if k != "mu_M" else (r[k] if isinstance(r[k], str) else ";".join(repr(m) for m in r[k]))
                for r in rows] for k in ENSEMBLE_COLUMNS}
    return write_csv_atomic(path, cols)


def _mean_se(x) -> tuple[float, float, int]:
    import numpy as np
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return math.nan, math.nan, 0
    return float(a.mean()), (float(a.std(ddof=1)) / math.sqrt(a.size) if a.size > 1 else math.nan), int(a.size)


def criterion(rows: list[dict], cases: dict) -> list[dict]:
    """Per case and setting: the first-cycle and pooled later-cycle means ± SE, their differences from
    the case's reference, the bound max(1 %, 2·√(SE₁² + SE₂²)) and the verdicts."""
    out = []
    for cn, case in cases.items():
        ref_name = case[4]
        group = {}
        for r in rows:
            if r["case"] == cn:
                group.setdefault(r["setting"], []).append(r)
        stats = {}
        for sn, members in group.items():
            first = [m["mu_M"][0] for m in members if m["mu_M"]]
            later = [x for m in members for x in m["mu_M"][1:]]
            stats[sn] = {"first": _mean_se(first), "later": _mean_se(later), "members": len(members),
                         "steps": sum(m["n_steps"] for m in members) / len(members),
                         "wall": sum(m["wall_s"] for m in members) / len(members),
                         "min_slips": min(m["n_slip_events"] for m in members)}
        ref = stats.get(ref_name)
        for sn in [ref_name, *case[5]]:
            if sn not in stats:
                continue
            st = stats[sn]
            row = {"case": cn, "setting": sn, "reference": ref_name, **st}
            if ref is not None and sn != ref_name:
                (f, fse, _), (fr, frse, _) = st["first"], ref["first"]
                (l, lse, _), (lr, lrse, _) = st["later"], ref["later"]
                row["d_first"] = f / fr - 1.0
                row["first_ok"] = abs(row["d_first"]) <= TOL
                se2 = math.hypot(lse, lrse) if math.isfinite(lse) and math.isfinite(lrse) else math.nan
                bound = max(TOL * abs(lr), 2.0 * se2) if math.isfinite(se2) else TOL * abs(lr)
                row["d_later"] = l / lr - 1.0
                row["later_bound"] = bound / abs(lr)
                row["later_ok"] = abs(l - lr) <= bound
                row["passes"] = row["first_ok"] and row["later_ok"]
                row["steps_over_ref"] = st["steps"] / ref["steps"]
            surv = stats.get("survey")
            row["wall_over_survey"] = st["wall"] / surv["wall"] if surv else math.nan
            out.append(row)
    return out


def criterion_table(crit: list[dict]) -> str:
    lines = ["| case | setting | members × bulk slips | μ_M first cycle (mean ± SE) | Δ first | later cycles pooled "
             "(mean ± SE, n) | Δ later | bound | passes | steps / member | steps / reference | wall / member (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in crit:
        (f, fse, _), (l, lse, n) = r["first"], r["later"]
        is_ref = r["setting"] == r["reference"]
        pct = (lambda x: f"{100 * x:+.2f} %")
        ok = "reference" if is_ref else ("yes" if r["passes"] else
                                         "no (" + ", ".join(w for w, k in (("first", "first_ok"), ("later", "later_ok"))
                                                            if not r[k]) + ")")
        lines.append(
            f"| {r['case']} | {r['setting']} | {r['members']} × ≥{r['min_slips']} | {f:.4f} ± {fse:.4f} | "
            f"{'' if is_ref else pct(r['d_first'])} | {l:.4f} ± {lse:.4f} ({n}) | "
            f"{'' if is_ref else pct(r['d_later'])} | {'' if is_ref else '±%.2f %%' % (100 * r['later_bound'])} | "
            f"{ok} | {r['steps']:.0f} | {'1.00' if is_ref else '%.2f' % r['steps_over_ref']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def criterion_figure(crit: list[dict], path: Path) -> Path:
    """One panel per case: the first-cycle and pooled later-cycle means of every setting against the
    reference (%, ± 2 SE combined), with the ±1 % band and the later-cycle bound."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from frictionfem.io.plots import save_png
    cases = list(dict.fromkeys(r["case"] for r in crit))
    ncol = min(3, len(cases))
    nrow = math.ceil(len(cases) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(6.4, 4.4 * ncol), 3.4 * nrow + 0.7), squeeze=False)
    for ax, c in zip(axes.flat, cases):
        rs = [r for r in crit if r["case"] == c and r["setting"] != r["reference"]]
        ref = next((r for r in crit if r["case"] == c and r["setting"] == r["reference"]), None)
        ax.axhspan(-100 * TOL, 100 * TOL, color="0.9", zorder=0)
        ax.axhline(0.0, color="k", lw=0.8)
        for i, r in enumerate(rs):
            for j, (q, mark) in enumerate((("first", "o"), ("later", "s"))):
                m, se, _ = r[q]
                mr, ser, _ = ref[q]
                err = 200 * math.hypot(se, ser) / mr if math.isfinite(se) and math.isfinite(ser) else 0.0
                ok = r["first_ok"] if q == "first" else r["later_ok"]
                ax.errorbar(i + 0.15 * (2 * j - 1), 100 * (m / mr - 1), yerr=err, fmt=mark, ms=7, capsize=3,
                            color="C2" if ok else "C3", mfc="none" if q == "later" else None)
        ax.set_xticks(range(len(rs)), [r["setting"] for r in rs])
        ax.set_xlim(-0.6, len(rs) - 0.4)
        lo, hi = ax.get_ylim()
        ax.set_ylim(min(lo, -2.0), max(hi, 2.0))
        ax.set_title(f"{c} (reference: {ref['setting'] if ref else '?'})", fontsize=10)
        ax.set_ylabel("μ_M against the reference (%)")
    for ax in list(axes.flat)[len(cases):]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], ls="", marker="o", color="0.3", label="first cycle, mean ± 2 SE"),
               plt.Line2D([], [], ls="", marker="s", mfc="none", color="0.3", label="later cycles pooled, mean ± 2 SE"),
               plt.Line2D([], [], ls="", marker="s", color="C2", label="passes"),
               plt.Line2D([], [], ls="", marker="s", color="C3", label="fails"),
               plt.Rectangle((0, 0), 1, 1, color="0.9", label="±1 %")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("Converged in distribution? Ensemble means of μ_M against the reference of each case", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return save_png(fig, path)


def ensemble_main(a) -> list[dict]:
    """Run (or, with --results, only read) the ensembles and write the criterion's table and figure."""
    from frictionfem.io.rundir import write_text_atomic
    cases = QUICK_ENSEMBLE_CASES if a.quick else {c: ENSEMBLE_CASES[c] for c in a.ens_cases}
    n = a.ensemble
    wanted = [(cn, c, sn, i) for cn, c in cases.items() for sn in (c[4], *c[5]) for i in range(n)]
    csv_path = a.out / "accuracy_ensembles.csv"
    run_settings = getattr(a, "ens_settings", None)
    if a.results is not None:
        rows = [r for r in read_rows(a.results) if r["case"] in cases]
        have = {(r["case"], r["setting"], r["member"]) for r in rows}
        for cn, _, sn, i in wanted:
            if (cn, sn, i) not in have:
                print(f"not run yet: {cn}/{sn}/member_{i:03d}")
    else:
        from joblib import Parallel, delayed
        a.out.mkdir(parents=True, exist_ok=True)
        resume = getattr(a, "resume_from", None)
        rows = read_rows(csv_path) if csv_path.exists() else (read_rows(resume) if resume is not None else [])
        have = {(r["case"], r["setting"], r["member"]) for r in rows}
        todo = [w for w in wanted if (w[0], w[2], w[3]) not in have and (run_settings is None or w[2] in run_settings)]
        # longest first (the references), so the two workers finish together
        todo.sort(key=lambda w: (0 if w[2] == w[1][4] else 1, -w[1][0] ** -2 * w[1][2]))
        for row in Parallel(n_jobs=a.jobs, return_as="generator_unordered", verbose=0)(
                delayed(run_member)(cn, c, sn, i, a.eps, a.out, a.force) for cn, c, sn, i in todo):
            rows.append(row)
            write_rows(csv_path, rows)
            print(f"{row['case']}/{row['setting']}/member_{row['member']:03d}: mu_M "
                  f"{' / '.join('%.4f' % m for m in row['mu_M'])}, "
                  f"{row['n_steps']} steps, {row['wall_s']:.0f} s", flush=True)
    crit = criterion(rows, cases)
    md = criterion_table(crit)
    a.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(a.out / "accuracy_criterion.md", md)
    if crit:
        criterion_figure(crit, a.out / "accuracy_criterion.png")
    print(md)
    print(f"wrote {a.out / 'accuracy_criterion.md'}, accuracy_criterion.png"
          + ("" if a.results is not None else f", {csv_path}"))
    return crit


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
    ap.add_argument("--ensemble", type=int, default=0, metavar="N",
                    help="the criterion in distribution: ensembles of N >= 2 members per setting "
                         "(cases: " + ", ".join(ENSEMBLE_CASES) + ")")
    ap.add_argument("--eps", type=float, default=1e-6, help="ensemble: relative perturbation of the top pressure")
    ap.add_argument("--results", type=Path, default=None, metavar="CSV",
                    help="ensemble: run nothing, draw the table and figure from the rows of this CSV")
    ap.add_argument("--settings", default=None,
                    help="ensemble: comma-separated subset of the settings to run (default: each case's reference "
                         "and its settings; the table judges what has been run)")
    ap.add_argument("--resume-from", type=Path, default=None, metavar="CSV",
                    help="ensemble: start from the finished members in this CSV (e.g. the committed "
                         "docs/results/data/accuracy_ensembles.csv) when --out holds none yet")
    a = ap.parse_args(argv)
    if a.results is not None and not a.ensemble:
        a.ensemble = 4
    if a.ensemble:
        if a.ensemble < 2:
            ap.error(f"--ensemble must be >= 2 (a standard error needs two members), got {a.ensemble}")
        if not 0 <= a.eps < 1e-2:
            ap.error(f"--eps must be in [0, 0.01), got {a.eps}")
        if a.jobs < 1:
            ap.error(f"--jobs must be >= 1, got {a.jobs}")
        if a.results is not None and not a.results.is_file():
            ap.error(f"--results: no such file: {a.results}")
        given = a.cases != ",".join(CASES)
        a.ens_cases = [c.strip() for c in a.cases.split(",") if c.strip()] if given else list(ENSEMBLE_CASES)
        bad = [c for c in a.ens_cases if c not in ENSEMBLE_CASES]
        if bad and not a.quick:
            ap.error(f"--cases: unknown {bad}; allowed with --ensemble: {', '.join(ENSEMBLE_CASES)}")
        a.ens_settings = None
        if a.settings is not None:
            a.ens_settings = [t.strip() for t in a.settings.split(",") if t.strip()]
            bad = [t for t in a.ens_settings if t not in ENSEMBLE_SETTINGS]
            if bad or not a.ens_settings:
                ap.error(f"--settings: unknown {bad or 'none given'}; allowed: {', '.join(ENSEMBLE_SETTINGS)}")
        if a.resume_from is not None and not a.resume_from.is_file():
            ap.error(f"--resume-from: no such file: {a.resume_from}")
        return a, None, None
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
    if a.ensemble:
        return ensemble_main(a)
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
