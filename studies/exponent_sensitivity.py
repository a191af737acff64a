"""Can the exponent regression tests fail?  Rerun an entry of tests/exponent_expectations.toml with one
physical key scaled and see whether the test's band still holds.

For an entry (its base model, ``[*.set]`` and ``[*.grid]``) this runs the entry's sweep as it is (the
baseline: what ``tests/test_sweep.py::test_exponent_regression`` runs) and once per ``--scale KEY=FACTOR``
with that key multiplied by the factor, fits each exactly as the test fits
(``frictionfem.fit.fit_results`` with the entry's ``[*.fit]`` columns, 1000 bootstrap resamples, seed 0),
and reports whether the test's assertion ``|a - a_expected| <= tolerance`` would hold.  A regression test
that still passes when v_c or eta1 doubles does not guard the physics.

    python studies/exponent_sensitivity.py --entry block_h20 --jobs 2 --out runs/sensitivity
    python studies/exponent_sensitivity.py --entry block_h10 --scale friction.v_c=2 --out runs/sensitivity
    python studies/exponent_sensitivity.py --quick --out /tmp/sens_quick     # entry "block", v_c x 2 (~1 min)
    python studies/exponent_sensitivity.py --entry block_h10 --members 4 --out runs/sensitivity  # + the members' spread

Default scales: ``friction.v_c=2`` and ``material.eta1=2`` (the study's checks).  Each case is a
resumable sweep in ``OUT/<entry>/<case>/`` (a rerun skips finished points).  Points are named by the hash
of their config, so finished points of another sweep with the same settings (a study's
``points/<hash>/`` folders) can be copied into ``OUT/<entry>/baseline/points/`` to save the baseline's runs.

Output in ``OUT/<entry>/``: ``sensitivity.json`` and ``sensitivity.md`` (a table a case), and
``sensitivity.png`` (a with its bootstrap 95 % CI per case against the test's band).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EXPECT = ROOT / "tests" / "exponent_expectations.toml"
DEFAULT_SCALES = ("friction.v_c=2", "material.eta1=2")


def parse_scale(text: str) -> tuple[str, float]:
    """``"section.key=factor"`` -> (dotted key, factor); a clear error otherwise."""
    if "=" not in text:
        raise ValueError(f"--scale {text!r}: expected KEY=FACTOR, e.g. friction.v_c=2")
    key, val = text.split("=", 1)
    key = key.strip()
    if key.count(".") != 1:
        raise ValueError(f"--scale {text!r}: KEY must be section.key, e.g. friction.v_c")
    try:
        f = float(val)
    except ValueError:
        raise ValueError(f"--scale {text!r}: FACTOR must be a number, got {val!r}") from None
    if not (math.isfinite(f) and f > 0.0):
        raise ValueError(f"--scale {text!r}: FACTOR must be finite and > 0")
    return key, f


def entry_sweep(entry: dict, extra_set: dict | None = None):
    """The entry's sweep (as the test builds it), with ``extra_set`` added to its [set]."""
    from frictionfem.sweep import sweep_from_dict
    st = dict(entry["set"])
    st.update(extra_set or {})
    return sweep_from_dict({"base": str(ROOT / entry["base"]), "kind": entry["kind"], "set": st,
                            "grid": dict(entry["grid"])}, origin="exponent_sensitivity", base_dir=ROOT)


def base_value(sweep, key: str) -> float:
    """The value of ``key`` in the (validated) config of the sweep's first point."""
    sec, k = key.split(".")
    cfg = sweep.points[0].config
    try:
        v = getattr(getattr(cfg, sec), k)
    except AttributeError:
        raise ValueError(f"--scale: no key {key!r} in a {sweep.kind} config") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"--scale: key {key!r} is not numeric ({v!r})")
    return float(v)


def run_case(entry: dict, out: Path, jobs: int, extra_set=None) -> dict:
    """Run one case's sweep into ``out`` and fit it as the test does."""
    from frictionfem.fit import fit_results
    from frictionfem.sweep import run_sweep
    sw = entry_sweep(entry, extra_set)
    t0 = time.perf_counter()
    res = run_sweep(sw, jobs=jobs, out=out)
    wall = time.perf_counter() - t0
    if res.n_failed:
        return {"status": "failed", "wall_s": wall, "error": "; ".join(str(r["error"])[:200] for r in res.rows
                                                                        if r["status"] != "ok")}
    f = entry["fit"]
    fit = fit_results(out / "results.csv", x=f["x"], y=f["y"], y0=f["y0"], ell=f["ell"], n_boot=1000, seed=0)
    g = fit["groups"][0]
    if g.get("status") != "ok":
        return {"status": "no fit", "wall_s": wall, "error": g.get("error", "")}
    dev = g["a"] - entry["a"]
    n_ok = g["range"]["n_points"] == entry["n_points_in_range"]
    return {"status": "ok", "wall_s": wall, "a": g["a"], "a_ci": list(g["a_ci"]), "r2": g["r2"],
            "n_points": g["range"]["n_points"], "deviation": dev,
            "test_passes": bool(abs(dev) <= entry["tolerance"] and n_ok)}


def member_spread_by_load(entry: dict, out: Path, jobs: int, n: int) -> dict:
    """For kinds without ensembles (the 3D block): ``n`` members, member i the entry's sweep with each load
    P_ext scaled by 1 + 1e-6·z (z standard normal, seeded i, one per point), each fitted as the test fits."""
    import statistics
    key = "loading.P_ext"
    loads = entry["grid"].get(key)
    if loads is None:
        return {"status": "failed", "error": f"the entry's grid has no {key} to perturb", "wall_s": 0.0}
    members, wall = [], 0.0
    for i in range(n):
        z = np.random.default_rng(i).standard_normal(len(loads))
        e = dict(entry, grid=dict(entry["grid"], **{key: [float(P * (1 + 1e-6 * zi)) for P, zi in zip(loads, z)]}))
        c = run_case(e, out / f"member_{i:03d}", jobs)
        wall += c["wall_s"]
        if c["status"] != "ok":
            return {"status": c["status"], "wall_s": wall, "error": f"member {i}: {c.get('error', '')}"}
        members.append({"member": i, "a": c["a"], "a_ci": c["a_ci"], "deviation": c["deviation"], "passes": c["test_passes"]})
    a = [m["a"] for m in members]
    return {"status": "ok", "wall_s": wall, "n": n, "members": members, "a_mean": statistics.fmean(a),
            "a_sd": statistics.stdev(a) if n > 1 else math.nan, "a_min": min(a), "a_max": max(a),
            "all_pass": all(m["passes"] for m in members), "perturbation": "P_ext × (1 + 1e-6·N(0, 1)) per point"}


def member_spread(entry: dict, out: Path, jobs: int, n: int) -> dict:
    """The entry's sweep as an ensemble of ``n`` members a point (the top pressure perturbed per node by 1e-6,
    member i seeded i: the chaotic later cycles take other branches, as on another machine), each member's
    points fitted as the test fits: the spread of a that the test's band must hold.  Kinds without ensembles
    (the 3D block) perturb the loads instead (:func:`member_spread_by_load`)."""
    if entry["kind"] != "block":
        return member_spread_by_load(entry, out, jobs, n)
    import json
    import statistics
    from frictionfem.fit import fit_results
    from frictionfem.sweep import RESULT_COLUMNS, run_sweep, sweep_from_dict, write_results
    from frictionfem.block.run import member_dir
    sw = sweep_from_dict({"base": str(ROOT / entry["base"]), "kind": entry["kind"], "set": dict(entry["set"]),
                          "grid": dict(entry["grid"]), "ensemble": n}, origin="exponent_sensitivity", base_dir=ROOT)
    t0 = time.perf_counter()
    res = run_sweep(sw, jobs=jobs, out=out)
    wall = time.perf_counter() - t0
    if res.n_failed:
        return {"status": "failed", "wall_s": wall}
    f = entry["fit"]
    members = []
    for i in range(n):
        rows = []
        for p in sw.points:
            s = json.loads((member_dir(p.run_dir(out), i) / "summary.json").read_text(encoding="utf-8"))
            cfg = p.config
            rows.append({"loading.P_ext": cfg.loading.P_ext, "P_ext": cfg.loading.P_ext, "L": cfg.geometry.L,
                         "F_N": s["F_N"], "mu_K": cfg.friction.mu_K, "mu_S": cfg.friction.mu_S,
                         "mu_M_first": s["mu_M_first"], "mu_M_steady": s["mu_M_steady"],
                         "mu_M_steady_stderr": s["mu_M_steady_stderr"], "status": "ok", "hash": p.hash,
                         "ell_c": (s.get("ell_c") or [math.nan])[0], "ell_c_two_line": (s.get("ell_c_two_line") or [math.nan])[0],
                         "ell_c_theory": s.get("ell_c_theory", math.nan),
                         "run_dir": str(member_dir(p.run_dir(out), i)), "error": "", "stop_reason": s.get("stop_reason", "")})
        csv = out / f"member_{i:03d}" / "results.csv"
        csv.parent.mkdir(parents=True, exist_ok=True)
        write_results(rows, csv, ["loading.P_ext"], RESULT_COLUMNS)
        g = fit_results(csv, x=f["x"], y=f["y"], y0=f["y0"], ell=f["ell"], n_boot=1000, seed=0)["groups"][0]
        if g.get("status") != "ok":
            return {"status": "no fit", "wall_s": wall, "error": f"member {i}: {g.get('error', '')}"}
        members.append({"member": i, "a": g["a"], "a_ci": list(g["a_ci"]), "deviation": g["a"] - entry["a"],
                        "passes": bool(abs(g["a"] - entry["a"]) <= entry["tolerance"]
                                       and g["range"]["n_points"] == entry["n_points_in_range"])})
    a = [m["a"] for m in members]
    return {"status": "ok", "wall_s": wall, "n": n, "members": members, "a_mean": statistics.fmean(a),
            "a_sd": statistics.stdev(a) if n > 1 else math.nan, "a_min": min(a), "a_max": max(a),
            "all_pass": all(m["passes"] for m in members)}


def table_md(name: str, entry: dict, cases: list[dict]) -> str:
    lines = [f"Entry `{name}`: a = {entry['a']} ± {entry['tolerance']} expected "
             f"({entry['fit']['y']} - {entry['fit']['y0']} = C {entry['fit']['x']}^a).", "",
             "| case | a | 95 % CI | a − a_expected | n | test | sweep wall |", "|---|---|---|---|---|---|---|"]
    for c in cases:
        if c["status"] != "ok":
            lines.append(f"| {c['case']} | {c['status']} | {c.get('error', '')[:80]} | | | fails | {c['wall_s']:.0f} s |")
            continue
        lines.append(f"| {c['case']} | {c['a']:.4f} | [{c['a_ci'][0]:.4f}, {c['a_ci'][1]:.4f}] | {c['deviation']:+.4f} "
                     f"| {c['n_points']} | {'passes' if c['test_passes'] else 'FAILS'} | {c['wall_s']:.0f} s |")
    return "\n".join(lines) + "\n"


def plot(name: str, entry: dict, cases: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [c for c in cases if c["status"] == "ok"]
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    a0, tol = entry["a"], entry["tolerance"]
    ax.axhspan(a0 - tol, a0 + tol, color="0.85", label=f"the test's band: {a0} ± {tol}")
    ax.axhline(a0, color="0.4", lw=1)
    for i, c in enumerate(ok):
        lo, hi = c["a_ci"]
        col = "C0" if c["test_passes"] else "C3"
        ax.errorbar([i], [c["a"]], yerr=[[c["a"] - lo], [hi - c["a"]]], fmt="o", color=col, capsize=4)
    ax.set_xticks(range(len(ok)), [c["case"] for c in ok], fontsize=8)
    ax.set_xlim(-0.5, len(ok) - 0.5)
    ax.set_ylabel("fitted exponent a (bootstrap 95 % CI)")
    ax.set_title(f"{name}: blue = the test passes, red = it fails", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    from frictionfem.io.plots import save_png
    save_png(fig, path, dpi=130)          # atomic
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--entry", default=None, help="entry of tests/exponent_expectations.toml (default block_h20; "
                                                  "--quick: block)")
    ap.add_argument("--scale", action="append", default=None, metavar="KEY=FACTOR",
                    help=f"scale one key (repeatable; default {' '.join(DEFAULT_SCALES)})")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="output folder (cases go to OUT/<entry>/<case>)")
    ap.add_argument("--quick", action="store_true", help="entry 'block' (H/8, first cycle), v_c x 2 only (CI)")
    ap.add_argument("--members", type=int, default=0, metavar="N",
                    help="also run the entry's sweep as an ensemble of N perturbed members and fit each: the spread "
                         "of a the band must hold (as between machines)")
    a = ap.parse_args(argv)
    entries = tomllib.loads(EXPECT.read_text(encoding="utf-8"))
    name = a.entry or ("block" if a.quick else "block_h20")
    if name not in entries:
        ap.error(f"--entry {name!r}: not in {EXPECT.relative_to(ROOT)}; known: {', '.join(sorted(entries))}")
    if a.jobs < 1:
        ap.error(f"--jobs {a.jobs}: must be >= 1")
    if a.members < 0 or a.members == 1:
        ap.error(f"--members {a.members}: must be 0 (none) or >= 2")
    scales = a.scale or (["friction.v_c=2"] if a.quick else list(DEFAULT_SCALES))
    try:
        parsed = [parse_scale(s) for s in scales]
        entry = entries[name]
        base = entry_sweep(entry)
        muts = [(k, f, base_value(base, k)) for k, f in parsed]
    except ValueError as e:
        ap.error(str(e))
    out = a.out / name
    out.mkdir(parents=True, exist_ok=True)
    cases = []
    todo = [("baseline", None)] + [(f"{k} x {f:g}", {k: v * f}) for k, f, v in muts]
    for label, extra in todo:
        folder = out / ("baseline" if extra is None else label.replace(" ", "").replace(".", "_"))
        print(f"{name}: {label} ...", flush=True)
        c = dict(run_case(entry, folder, a.jobs, extra), case=label, set=extra or {})
        cases.append(c)
        print("  " + (f"a = {c['a']:.4f} [{c['a_ci'][0]:.4f}, {c['a_ci'][1]:.4f}], deviation {c['deviation']:+.4f}: "
                      f"the test {'passes' if c['test_passes'] else 'FAILS'} ({c['wall_s']:.0f} s)"
                      if c["status"] == "ok" else f"{c['status']}: {c.get('error', '')}"), flush=True)
    md = table_md(name, entry, cases)
    spread = None
    if a.members > 1:
        print(f"{name}: {a.members} perturbed members ...", flush=True)
        spread = member_spread(entry, out / f"members_{a.members}", a.jobs, a.members)
        if spread["status"] == "ok":
            md += (f"\nPerturbed members ({spread['n']}, {spread.get('perturbation', 'top pressure × (1 + 1e-6·N(0, 1)) per node')}): a = "
                   + ", ".join(f"{m['a']:.4f}" for m in spread["members"])
                   + f"; mean {spread['a_mean']:.4f}, sd {spread['a_sd']:.4f}, range {spread['a_min']:.4f} … "
                   f"{spread['a_max']:.4f}; every member within the band: {'yes' if spread['all_pass'] else 'NO'} "
                   f"({spread['wall_s']:.0f} s)\n")
    print(md)
    from frictionfem.io.rundir import write_json_atomic, write_text_atomic
    write_json_atomic(out / "sensitivity.json", {"entry": name, "cases": cases, "members": spread,
                                                 "expected": {k: entry[k] for k in ("a", "a_ci", "tolerance")}})
    write_text_atomic(out / "sensitivity.md", md)
    png = plot(name, entry, cases, out / "sensitivity.png")
    print(f"wrote {out / 'sensitivity.json'}, {out / 'sensitivity.md'}, {png}")
    base_ok = cases[0]["status"] == "ok" and cases[0]["test_passes"]
    if not base_ok:
        print(f"note: the baseline itself does not pass the entry's band ({name})")
    return cases


if __name__ == "__main__":
    main()
