"""Which sparse direct solver factorises and solves the 3D block's step matrix fastest, and in how much
memory: SuperLU (``scipy.sparse.linalg.splu``, as :class:`frictionfem.block3d.operators.SparseFactor`
(backend "superlu")
calls it, and with COLAMD), CHOLMOD through ``cholespy``, through scikit-sparse and through ``cvxopt``
(the package's :class:`frictionfem.block3d.operators.BaseLastCholesky`), and MKL PARDISO through
``pypardiso``, on blocks 4×1×1 and 1×2×1 at H/5, H/10 and H/20 (docs/results/solvers_3d.md).

The step matrix is the one :class:`frictionfem.block3d.steppers.ImplicitStepper3D` factorises: the 3D
operators of ``models/iwashita2023_3d.toml`` (:func:`frictionfem.block3d.operators.build_operators`) with
the geometry and mesh of each case, A = a_M M + a_C (C + c_u K) with the stepper's coefficients at the
step Δt, restricted to the stepper's free DOFs F (the rod's x-DOFs and the fixed base z-DOFs removed).
The base DOFs inside F (tangential, then normal, per friction node) are what the base condensation
G2 = Eᵀ A_FF⁻¹ E, S = G2⁻¹ is built from.

Every (matrix, solver) pair is measured in a fresh single-threaded process (``OMP_NUM_THREADS=1`` and the
like): the factorisation's wall and CPU time, the median of five one-right-hand-side solves, one solve of
100 right-hand sides at once (wall and CPU), the process's peak resident set (and the set after loading
the matrix) and the relative residuals ‖A x − b‖/‖b‖ of the single solve and the worst of the 100.
``t_step_solves`` is what one step of the stepper asks of the factor: two solves of a plain factor
(trial base velocities, then the solution with the base forces), one forward and one back
substitution of ``base_last``.  ``t_S`` is the time to the condensed base stiffness S: read off the
factor for ``base_last``, from the base unit vectors (``--condense``) for the others.
Solvers that are not importable are listed as not installed, with the pip command.  ``--condense`` also
times the base condensation in each process, as ``ImplicitStepper.level`` builds it (column blocks of the
base unit vectors, then the dense inverse), with cond(G2) and the CG iterations on G2 to 1e-10.

For the small matrices (n ≤ 5000) the matrix is also checked against the stepper's own factor:
``ImplicitStepper3D.level`` at the same Δt must solve A_FF x = b to 1e-10 (``partition_residual``), so a
partition or coefficients that differ from the stepper's fail.

Timings on a shared machine are noisy; the CPU times are the steadier figure.  H/20 takes minutes per
solver and GiB of memory (SuperLU about 8 GiB at 4×1×1).

Usage::

    python studies/bench_solver3d.py --out runs/bench_solver3d          # H/5, H/10, H/20; Δt = 0.015, 1.5
    python studies/bench_solver3d.py --quick --out /tmp/bsq             # H/5 only, one Δt (seconds)
    python studies/bench_solver3d.py --sizes 5,10 --condense            # with the base condensation
    python studies/bench_solver3d.py --set geometry.h=0.5               # any 3D config override

Writes ``results.csv`` into ``--out``: one row per case × Δt × solver, with a ``status`` of ``ok``,
``not installed`` or ``failed: ...``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "iwashita2023_3d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]

#: block shapes: name -> (L, W, H)
SHAPES = {"b4": (4.0, 1.0, 1.0), "s12": (1.0, 2.0, 1.0)}
#: BDF2 steps measured: the step matrices equal M/Δt'² + C/Δt' + K at Δt' = 2Δt/3 = 0.01 and 1.0 (up to a factor)
DTS = (0.015, 1.5)

#: solver label -> (module to import, pip hint, what it is)
SOLVERS = {
    "splu_package": ("scipy", "scipy",
                     "SparseFactor(backend='superlu'): splu, MMD_AT_PLUS_A, diag_pivot_thresh=0, SymmetricMode"),
    "splu_colamd": ("scipy", "scipy", "splu, COLAMD ordering (scipy's default)"),
    "cholespy": ("cholespy", "pip install cholespy", "CHOLMOD (bundled, reference BLAS), CholeskySolverD"),
    "pardiso": ("pypardiso", "pip install pypardiso", "MKL PARDISO, mtype=2 (real SPD), upper triangle"),
    "cholmod": ("sksparse", "pip install scikit-sparse; needs the system SuiteSparse library",
                "scikit-sparse CHOLMOD (system SuiteSparse)"),
    "base_last": ("cvxopt", "pip install cvxopt",
                  "BaseLastCholesky: CHOLMOD through cvxopt, nested dissection of the interior, base DOFs last"),
}

#: modules a solver's measurement imports before it starts the clocks
PRELOAD = {"splu_package": ("scipy.sparse.linalg", "frictionfem.block3d.operators"),
           "splu_colamd": ("scipy.sparse.linalg",), "cholespy": ("cholespy",), "pardiso": ("pypardiso",),
           "cholmod": ("sksparse.cholmod",), "base_last": ("cvxopt.cholmod", "frictionfem.block3d.operators")}

#: the CSV's columns, in order
COLUMNS = ["case", "L", "W", "H", "element_size", "dt", "ndof", "n", "nnz", "n_base_nodes", "n_base_dofs",
           "solver", "status", "t_factor", "cpu_factor", "t_solve1", "t_solve100", "cpu_solve100",
           "rss_loaded_mib", "rss_peak_mib", "res1", "res100", "factor_nnz", "partition_residual",
           "t_assembly", "load1", "t_G2", "t_inv_G2", "cond_G2", "cg_iters_G2", "t_step_solves", "t_S"]

#: columns that always hold an integer
INT_COLUMNS = ("ndof", "n", "nnz", "n_base_nodes", "n_base_dofs")

PARTITION_CHECK_MAX = 5000
SINGLE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                  "NUMBA_NUM_THREADS")}


# -- the step matrix, from the package's operators and stepper -------------------------------------

def case_name(shape: str, size: int) -> str:
    """``b4_h10`` for shape ``b4`` at H/10."""
    return f"{shape}_h{size}"


def build_case(shape: str, size: int, dts, sets=()):
    """The stepper's free-DOF step matrices of one block at element size H/size, one per Δt.

    Returns (info, mats): ``info`` the sizes and the assembly time; ``mats`` a list of
    (dt, A_FF (CSR, full symmetric), bl (base DOFs inside F), coords (node coordinates of each DOF of F),
    partition_residual).
    """
    from frictionfem.block3d.config import load_config
    from frictionfem.block3d.operators import build_operators, dof_coordinates
    from frictionfem.block3d.steppers import ImplicitStepper3D, Loading
    L, W, H = SHAPES[shape]
    es = H / size
    cfg = load_config(MODEL, QUIET + [f"geometry.L={L!r}", f"geometry.W={W!r}", f"geometry.H={H!r}",
                                      f"mesh.element_size={es!r}"] + list(sets))
    t0 = time.perf_counter()
    ops = build_operators(cfg)
    t_asm = time.perf_counter() - t0
    st = ImplicitStepper3D(ops, cfg, Loading.from_config(cfg))
    bl = np.concatenate([st.b_loc, st.bz_loc]).astype(np.int64)
    info = dict(case=case_name(shape, size), L=L, W=W, H=H, element_size=es, ndof=ops.ndof, n=int(st.F.size),
                n_base_nodes=ops.n_base_nodes, n_base_dofs=int(bl.size), t_assembly=t_asm,
                divisions=(ops.nx, ops.ny, ops.nz))
    coords = dof_coordinates(ops, st.F)
    mats = []
    for dt in dts:
        aM, aC, cu = st.coefficients(dt)
        A = (aM * st.M + aC * ops.C + (aC * cu) * ops.K).tocsr()
        AFF = A[st.F][:, st.F].tocsr()
        AFF.sort_indices()
        pres = partition_residual(st, AFF, dt) if AFF.shape[0] <= PARTITION_CHECK_MAX else math.nan
        mats.append((dt, AFF, bl, coords, pres))
    return info, mats


def partition_residual(st, AFF, dt: float) -> float:
    """‖A_FF x − b‖/‖b‖ with x from the factor ``st.level`` builds at step ``dt``: small only when A_FF is
    the matrix the stepper factorises (same free DOFs, same coefficients)."""
    dt_max, cache = st.dt_max, st._cache
    try:
        st.dt_max, st._cache = dt, {}
        lu = st.level(0)["lu"]
    finally:
        st.dt_max, st._cache = dt_max, cache
    b = np.random.default_rng(7).standard_normal(AFF.shape[0])
    x = lu.solve(b)
    return float(np.linalg.norm(AFF @ x - b) / np.linalg.norm(b))


# -- one (matrix, solver) measurement, in a fresh process ------------------------------------------

def _rss_mib() -> float:
    """Peak resident set of this process, MiB: Linux's VmHWM (which, unlike ``ru_maxrss``, does not carry
    the parent's peak over a fork and exec), else ``getrusage``'s maximum."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _factor(A, solver: str, bl=None, coords=None):
    """(solve1, solveB, info) of one solver; solveB takes an (n, k) array.  ``info`` may carry ``step``, a
    step's solves (trial base velocities, then the solution with base forces), and ``schur``, the condensed
    base stiffness, where the solver provides them itself."""
    info = {}
    if solver == "base_last":
        from frictionfem.block3d.operators import BaseLastCholesky
        f = BaseLastCholesky(A, bl, coords)
        info["factor_nnz"] = int(f.factor_nnz)

        def step(r):
            y = f.forward(r)
            f.base_trial(y)
            return f.finish(y, np.zeros(f.nb))
        info["step"], info["schur"] = step, f.schur
        return f.solve, f.solve, info
    if solver == "splu_package":
        from frictionfem.block3d.operators import SparseFactor
        f = SparseFactor(A, "superlu")
        info["factor_nnz"] = int(f.lu.L.nnz + f.lu.U.nnz)
        return f.solve, f.solve, info
    if solver == "splu_colamd":
        import scipy.sparse.linalg as spla
        lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
        info["factor_nnz"] = int(lu.L.nnz + lu.U.nnz)
        return lu.solve, lu.solve, info
    if solver == "cholespy":
        from cholespy import CholeskySolverD, MatrixType
        Ac = A.tocsc()
        ch = CholeskySolverD(A.shape[0], Ac.indptr.astype(np.int32), Ac.indices.astype(np.int32),
                             Ac.data.copy(), MatrixType.CSC)

        def solve(r):
            r = np.ascontiguousarray(r, dtype=np.float64)
            x = np.empty_like(r)
            ch.solve(r, x)
            return x
        return solve, solve, info
    if solver == "pardiso":
        import pypardiso
        Au = sp.triu(A).tocsr()
        Au.sort_indices()
        ps = pypardiso.PyPardisoSolver(mtype=2)
        ps.set_iparm(18, -1)             # report the factor's nonzeros
        ps.factorize(Au)
        info["factor_nnz"] = int(ps.get_iparm(18))

        def solve(r):
            return ps.solve(Au, np.ascontiguousarray(r))
        return solve, solve, info
    if solver == "cholmod":
        from sksparse.cholmod import cholesky
        f = cholesky(A.tocsc())
        info["factor_nnz"] = int(f.L().nnz)
        return f, f, info
    raise SystemExit(f"unknown solver {solver}")


def measure(path: str, solver: str, condense: bool = False) -> dict:
    """Factor and solve the matrix stored at ``path`` with ``solver`` (in this process); the timings."""
    z = np.load(path)
    A = sp.csr_matrix((z["data"], z["indices"], z["indptr"]), shape=tuple(z["shape"]))
    bl = z["bl"]
    n = A.shape[0]
    # imports before the resident set after loading: the peak's rise is then the solver's own memory
    for mod in PRELOAD.get(solver, ()):
        importlib.import_module(mod)
    if condense:
        importlib.import_module("frictionfem.block.steppers")
    rng = np.random.default_rng(0)
    b = rng.standard_normal(n)
    B = np.ascontiguousarray(rng.standard_normal((n, 100)))
    out = {"rss_loaded_mib": _rss_mib()}
    t0, c0 = time.perf_counter(), time.process_time()
    solve1, solveB, info = _factor(A, solver, bl, z["coords"] if "coords" in z else None)
    out["t_factor"], out["cpu_factor"] = time.perf_counter() - t0, time.process_time() - c0
    step, schur = info.pop("step", None), info.pop("schur", None)
    out.update(info)
    x = solve1(b)                                    # warm-up
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        x = solve1(b)
        ts.append(time.perf_counter() - t0)
    out["t_solve1"] = float(np.median(ts))
    if step is not None:
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            step(b)
            ts.append(time.perf_counter() - t0)
        out["t_step_solves"] = float(np.median(ts))
        t0 = time.perf_counter()
        schur()
        out["t_S"] = time.perf_counter() - t0
    else:
        # a plain factor: the trial velocities and the final solution are two full solves
        out["t_step_solves"] = 2.0 * out["t_solve1"]
    out["res1"] = float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
    t0, c0 = time.perf_counter(), time.process_time()
    X = solveB(B)
    out["t_solve100"], out["cpu_solve100"] = time.perf_counter() - t0, time.process_time() - c0
    out["res100"] = float(np.max(np.linalg.norm(A @ X - B, axis=0) / np.linalg.norm(B, axis=0)))
    del X
    if condense and schur is None:
        out.update(condensation(solveB, n, bl))
        out["t_S"] = out["t_G2"] + out["t_inv_G2"]
    out["load1"] = os.getloadavg()[0]
    out["rss_peak_mib"] = _rss_mib()
    return out


def condensation(solveB, n: int, bl: np.ndarray) -> dict:
    """G2 = Eᵀ A⁻¹ E in column blocks and S = G2⁻¹, as ``ImplicitStepper.level`` builds them; cond(G2) and
    the CG iterations on G2 (relative tolerance 1e-10, one random right-hand side)."""
    import scipy.sparse.linalg as spla
    from frictionfem.block.steppers import ImplicitStepper
    nb = bl.size
    width = max(1, min(nb, ImplicitStepper.condense_bytes // (8 * n)))
    G2 = np.empty((nb, nb))
    t0 = time.perf_counter()
    for j0 in range(0, nb, width):
        j1 = min(nb, j0 + width)
        Eb = np.zeros((n, j1 - j0))
        Eb[bl[j0:j1], np.arange(j1 - j0)] = 1.0
        G2[:, j0:j1] = solveB(Eb)[bl, :]
        del Eb
    t_G2 = time.perf_counter() - t0
    t0 = time.perf_counter()
    G2 = 0.5 * (G2 + G2.T)
    S = np.linalg.inv(G2)
    S = 0.5 * (S + S.T)
    t_inv = time.perf_counter() - t0
    del S
    ev = np.linalg.eigvalsh(G2)
    r = np.random.default_rng(3).standard_normal(nb)
    it = [0]

    def count(_):
        it[0] += 1
    spla.cg(G2, r, rtol=1e-10, maxiter=5000, callback=count)
    return {"t_G2": t_G2, "t_inv_G2": t_inv, "cond_G2": float(ev[-1] / ev[0]), "cg_iters_G2": it[0]}


def run_child(path: Path, solver: str, condense: bool, timeout: float) -> dict:
    """:func:`measure` in a fresh single-threaded process: its result, or ``{"status": "failed: ..."}``."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(path), solver]
    if condense:
        cmd.append("--condense")
    env = dict(os.environ, **SINGLE_THREAD)
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"status": f"failed: over {timeout:g} s"}
    if res.returncode != 0:
        tail = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {"status": f"failed: exit {res.returncode}: {tail[:200]}"}
    d = json.loads(res.stdout.strip().splitlines()[-1])
    d["status"] = "ok"
    return d


def available(solver: str) -> bool:
    """Whether the solver's Python module can be imported here."""
    return importlib.util.find_spec(SOLVERS[solver][0]) is not None


# -- the table ------------------------------------------------------------------------------------

def _f(x, fmt):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def print_table(rows, condense: bool) -> None:
    """One table per (case, Δt), fastest factorisation first."""
    keys = []
    for r in rows:
        if (r["case"], r["dt"]) not in keys:
            keys.append((r["case"], r["dt"]))
    for case, dt in keys:
        rs = [r for r in rows if r["case"] == case and r["dt"] == dt]
        r0 = rs[0]
        print(f"\n{case}  dt = {dt:g}: n = {r0['n']}, nnz = {r0['nnz']}, base DOFs {r0['n_base_dofs']}, "
              f"assembly {r0['t_assembly']:.1f} s, partition residual {_f(r0['partition_residual'], '.1e')}")
        head = (f"  {'solver':13s} {'factor s (CPU)':>17s} {'1 RHS ms':>9s} {'100 RHS s (CPU)':>17s} "
                f"{'peak MiB':>9s} {'residual 1 / 100':>19s} {'step ms':>8s} {'S s':>7s}")
        if condense:
            head += f" {'G2 s':>8s} {'inv s':>7s} {'cond':>7s} {'CG':>4s}"
        print(head)
        ok = sorted((r for r in rs if r["status"] == "ok"), key=lambda r: r["t_factor"])
        for r in ok:
            line = (f"  {r['solver']:13s} {r['t_factor']:8.2f} ({r['cpu_factor']:6.2f}) {1e3 * r['t_solve1']:9.2f} "
                    f"{r['t_solve100']:8.3f} ({r['cpu_solve100']:6.3f}) {r['rss_peak_mib']:9.0f} "
                    f"{r['res1']:9.1e} / {r['res100']:7.1e} {_f(1e3 * r.get('t_step_solves', math.nan), '8.2f')} "
                    f"{_f(r.get('t_S', math.nan), '7.2f')}")
            if condense:
                line += (f" {_f(r['t_G2'], '8.2f')} {_f(r['t_inv_G2'], '7.2f')} {_f(r['cond_G2'], '7.1f')} "
                         f"{_f(r['cg_iters_G2'], '4d')}")
            print(line)
        for r in rs:
            if r["status"] == "not installed":
                print(f"  {r['solver']:13s} not installed ({SOLVERS[r['solver']][1]})")
            elif r["status"] != "ok":
                print(f"  {r['solver']:13s} {r['status']}")


def write_csv(path: Path, rows) -> Path:
    """``results.csv``: the rows under :data:`COLUMNS` (missing values as nan)."""
    from frictionfem.io.rundir import write_csv_atomic
    cols = {}
    for c in COLUMNS:
        vals = [r.get(c, math.nan) for r in rows]
        if c in ("case", "solver", "status"):
            cols[c] = np.array([str(v) for v in vals], dtype=object)
        elif c in INT_COLUMNS:
            cols[c] = np.array([int(v) for v in vals], dtype=np.int64)
        else:
            cols[c] = np.array([math.nan if v is None else float(v) for v in vals])
    return write_csv_atomic(path, cols)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="H/5 only, one Δt (well under a minute)")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_solver3d", help="output folder")
    ap.add_argument("--shapes", default="b4,s12", help="comma-separated subset of " + ",".join(SHAPES))
    ap.add_argument("--sizes", default=None, help="element sizes as H/N: comma-separated N (default 5,10,20; "
                    "--quick: 5)")
    ap.add_argument("--dts", default=None, help="BDF2 steps Δt (default 0.015,1.5; --quick: 0.015)")
    ap.add_argument("--solvers", default=",".join(SOLVERS), help="comma-separated subset of " + ",".join(SOLVERS))
    ap.add_argument("--condense", action="store_true", help="also time the base condensation (G2, S = G2⁻¹)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="3D config override (repeatable), e.g. geometry.h=0.5")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed per (matrix, solver)")
    ap.add_argument("--child", nargs=2, metavar=("NPZ", "SOLVER"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child[0], args.child[1], args.condense)))
        return None
    shapes = args.shapes.split(",")
    solvers = args.solvers.split(",")
    for bad, allowed, what in ((set(shapes) - set(SHAPES), SHAPES, "--shapes"),
                               (set(solvers) - set(SOLVERS), SOLVERS, "--solvers")):
        if bad:
            ap.error(f"{what}: unknown {sorted(bad)}; allowed: {', '.join(allowed)}")
    sizes = [int(s) for s in (args.sizes or ("5" if args.quick else "5,10,20")).split(",")]
    dts = [float(s) for s in (args.dts or ("0.015" if args.quick else ",".join(map(str, DTS)))).split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    print("solvers: " + "; ".join(f"{s} ({'ok' if available(s) else 'not installed: ' + SOLVERS[s][1]})"
                                  for s in solvers))
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_solver3d_") as tmp:
        for size in sizes:
            for shape in shapes:
                info, mats = build_case(shape, size, dts, args.set)
                print(f"{info['case']}: {'x'.join(map(str, info['divisions']))} elements, ndof {info['ndof']}, "
                      f"n = {info['n']}, base nodes {info['n_base_nodes']}, base DOFs {info['n_base_dofs']}, "
                      f"assembly {info['t_assembly']:.1f} s", flush=True)
                for dt, AFF, bl, coords, pres in mats:
                    path = Path(tmp) / f"{info['case']}_dt{dt:g}.npz"
                    np.savez(path, data=AFF.data, indices=AFF.indices, indptr=AFF.indptr, shape=AFF.shape, bl=bl,
                             coords=coords)
                    base = {k: v for k, v in info.items() if k != "divisions"}
                    base.update(dt=dt, nnz=int(AFF.nnz), partition_residual=pres)
                    del AFF
                    for s in solvers:
                        r = dict(base, solver=s)
                        if not available(s):
                            r["status"] = "not installed"
                        else:
                            r.update(run_child(path, s, args.condense, args.timeout))
                        rows.append(r)
                        if r["status"] == "ok":
                            print(f"   dt {dt:g} {s:13s} factor {r['t_factor']:.2f} s (CPU {r['cpu_factor']:.2f}), "
                                  f"peak {r['rss_peak_mib']:.0f} MiB, residual {r['res1']:.1e}", flush=True)
                        write_csv(args.out / "results.csv", rows)       # after every row: a partial run keeps its rows
                    path.unlink()
    print_table(rows, args.condense)
    print(f"\nwrote {args.out / 'results.csv'}")
    return rows


if __name__ == "__main__":
    main()
