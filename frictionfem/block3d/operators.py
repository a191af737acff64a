"""Finite-element operators of the 3D block (scikit-fem): mesh, K, C, M, loads, DOF maps.

The block occupies 0 ≤ x ≤ L, 0 ≤ y ≤ W, 0 ≤ z ≤ H and is meshed with trilinear hexahedra
(``MeshHex.init_tensor``, ``ElementVector(ElementHex1())``) of size about
``mesh.element_size`` (rounded so that whole elements fit L, W and H).

Material (Kelvin–Voigt), as in 2D (:mod:`frictionfem.block.operators`) with d = 3: the elastic
Lamé pair λ = Eν/((1+ν)(1−2ν)), μ = E/(2(1+ν)); the viscous stress
σ_v = η1 (∇v + ∇vᵀ − (2/3)(∇·v) I) + η2 (∇·v) I (``viscous_form = "deviatoric"``, the
viscous Lamé pair μ_v = η1, λ_v = η2 − (2/3)η1) or η1 (∇v + ∇vᵀ) + η2 (∇·v) I (``"full"``,
λ_v = η2).  Mass is lumped (row sums of the consistent mass, all positive for the trilinear hex).

Boundary pieces
---------------
* top (z = H): uniform normal pressure, nodal loads ``f_top`` for a unit pressure;
* base (z = 0): the friction nodes, each with its tangential DOFs (x, y) and normal DOF z;
  ``trib`` are the tributary areas (∫ of the nodal shape function over the base);
* rod: the trailing-face (x = 0) nodes with |z − h| ≤ rod_band across the whole width (at
  least the row nearest to h) have u_x = U(t) prescribed, u_y and u_z free; F_T is their
  summed reaction;
* ``geometry.plane_strain = true`` holds u_y = 0 at every node (all y-DOFs prescribed): the
  plane-strain limit, whose base friction is then along x only.

The DOF maps carry the names the shared implicit stepper (:class:`frictionfem.block.steppers.ImplicitStepper`)
reads: ``base_x`` holds the *tangential* DOFs of the friction nodes, component-major
(``[x-DOFs; y-DOFs]``, x only under plane strain), ``base_z`` their normal DOFs, and
``fixed_z_extra`` every DOF held at zero (the base z-DOFs of rod nodes and, under plane
strain, the y-DOFs).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
# Mesh: the annotation of the fields shared with the 2D operators (the dataclass signature resolves it here)
from skfem import Basis, ElementHex1, ElementVector, Mesh, MeshHex, asm  # noqa: F401
from skfem.models.elasticity import linear_elasticity

from ..block.operators import NodalDofs, elastic_lame, lumped_mass, mesh_divisions, unit_face_loads, viscous_lame

__all__ = ["Block3DOperators", "build_operators", "mesh_divisions_3d", "cell_stress", "SparseFactor",
           "BaseLastCholesky", "factorise_sparse", "nested_dissection", "dof_coordinates"]


@dataclass
class Block3DOperators(NodalDofs):
    """Everything the 3D stepper needs, in scikit-fem's interleaved global DOF numbering: the fields and
    DOF maps (``ndof``, ``x_dofs``, ``z_dofs``, ``points``, ``nodal``) of
    :class:`frictionfem.block.operators.NodalDofs` (``mesh`` a MeshHex; ``base_x`` the tangential DOFs
    of the friction nodes, ``[x-DOFs; y-DOFs]``, x only under plane strain), then the 3D block's own."""

    base_nodes: np.ndarray     # mesh node index of each friction node
    base_xy: np.ndarray        # (n, 2) coordinates (x, y) of the friction nodes
    trib: np.ndarray           # tributary area of each friction node
    rod_x: np.ndarray          # x-DOFs pushed by the rod
    fixed_z_extra: np.ndarray  # DOFs held at zero (base z of rod nodes; every y-DOF under plane strain)
    n_tangential: int          # tangential components per friction node: 2, or 1 under plane strain
    nx: int
    ny: int
    nz: int
    L: float
    W: float
    H: float
    lam: float
    mu: float
    lam_v: float
    mu_v: float

    @property
    def n_base_nodes(self) -> int:
        """Number of friction nodes on the base."""
        return int(self.base_z.size)

    @property
    def min_element_height(self) -> float:
        """The smallest element edge, min(L/nx, W/ny, H/nz): what the stepper's front time scale uses."""
        return min(self.L / self.nx, self.W / self.ny, self.H / self.nz)

    @property
    def y_dofs(self) -> np.ndarray:
        """Indices of the u_y degrees of freedom, one per mesh node."""
        return self.basis.nodal_dofs[1]

    @property
    def cells(self) -> np.ndarray:
        """Hexahedra as (ncells, 8) node indices in VTK's order (bottom face, then top face, each
        counter-clockwise seen from above)."""
        t = self.mesh.t.T
        p = self.mesh.p
        out = np.empty_like(t)
        for c in range(t.shape[0]):
            nodes = t[c]
            xyz = p[:, nodes]
            lo = xyz.min(axis=1)
            key = np.round((xyz - lo[:, None]) / np.maximum(np.ptp(xyz, axis=1)[:, None], 1e-300)).astype(int)
            order = {(int(a), int(b), int(cc)): nodes[j] for j, (a, b, cc) in enumerate(key.T)}
            out[c] = [order[(0, 0, 0)], order[(1, 0, 0)], order[(1, 1, 0)], order[(0, 1, 0)],
                      order[(0, 0, 1)], order[(1, 0, 1)], order[(1, 1, 1)], order[(0, 1, 1)]]
        return out


def mesh_divisions_3d(L: float, W: float, H: float, element_size: float) -> tuple[int, int, int]:
    """Elements along x, y and z for a block L × W × H meshed with cubes of side about ``element_size``.

    Parameters
    ----------
    L, W, H : float
        block length, width and height (units of H).
    element_size : float
        target element edge (units of H).

    Returns
    -------
    tuple of int
        (nx, ny, nz), each the nearest integer to the side over ``element_size`` and at least 1.
    """
    nx, nz = mesh_divisions(L, H, element_size)
    ny, _ = mesh_divisions(W, H, element_size)
    return nx, ny, nz


def elasticity_matrices(mesh, basis, pairs) -> list:
    """The linear-elasticity stiffness ∫ (2μ ε(u):ε(v) + λ (∇·u)(∇·v)) for each Lamé pair of ``pairs``.

    The block's mesh is a tensor grid of equal boxes, so every element has the same element matrices:
    they are computed once, with scikit-fem on a one-element mesh of that box, for the two parts
    (the λ part ∫ (∇·u)(∇·v) and the μ part ∫ 2 ε(u):ε(v)), and scattered; each matrix of ``pairs`` is
    then their combination.  On any other mesh (boxes not all equal, or numbered differently) it falls
    back to ``skfem.asm`` element by element.  The two agree to round-off
    (``tests/test_block3d.py::test_equal_box_assembly_equals_skfem``).

    Parameters
    ----------
    mesh : skfem.MeshHex
        the block's mesh.
    basis : skfem.Basis
        its vector basis (``ElementVector(ElementHex1())``).
    pairs : sequence of (float, float)
        (λ, μ) pairs.

    Returns
    -------
    list of scipy.sparse.csr_matrix
        one matrix per pair.
    """
    t, pts = mesh.t, mesh.p
    corners = pts[:, t] - pts[:, t[:1]]                        # (3, 8, nel): each element's shape
    if t.shape[1] and np.allclose(corners, corners[:, :, :1], rtol=0.0, atol=1e-12 * np.ptp(pts)):
        box = MeshHex(corners[:, :, 0] + pts[:, t[0, 0]][:, None], np.arange(8)[:, None])
        b1 = Basis(box, basis.elem, quadrature=(basis.X, basis.W))
        d1 = b1.element_dofs[:, 0]
        parts = [asm(linear_elasticity(1.0, 0.0), b1).toarray()[np.ix_(d1, d1)],
                 asm(linear_elasticity(0.0, 1.0), b1).toarray()[np.ix_(d1, d1)]]
        dofs = basis.element_dofs                              # (24, nel)
        rows = np.repeat(dofs, dofs.shape[0], axis=0).ravel(order="F")
        cols = np.tile(dofs, (dofs.shape[0], 1)).ravel(order="F")
        n, nel = basis.N, dofs.shape[1]
        out = []
        for lam, mu in pairs:
            ke = lam * parts[0] + mu * parts[1]
            data = np.tile(ke.ravel(), nel)
            out.append(sp.csr_matrix((data, (rows, cols)), shape=(n, n)))
        return out
    return [asm(linear_elasticity(lam, mu), basis).tocsr() for lam, mu in pairs]


def build_operators(cfg) -> Block3DOperators:
    """Assemble the 3D block's operators.

    Parameters
    ----------
    cfg : frictionfem.block3d.config.Config
        a validated 3D block configuration.

    Returns
    -------
    Block3DOperators
        mesh, basis, K, C, lumped mass, unit top load and the DOF maps.
    """
    g, mat, msh = cfg.geometry, cfg.material, cfg.mesh
    L, W, H = g.L, g.W, g.H
    nx, ny, nz = mesh_divisions_3d(L, W, H, msh.element_size)
    mesh = MeshHex.init_tensor(np.linspace(0.0, L, nx + 1), np.linspace(0.0, W, ny + 1),
                               np.linspace(0.0, H, nz + 1))
    tol = 1e-9 * max(L, W, H)
    mesh = mesh.with_boundaries({
        "bottom": lambda x: np.abs(x[2]) < tol,
        "top": lambda x: np.abs(x[2] - H) < tol,
    })
    basis = Basis(mesh, ElementVector(ElementHex1()))
    lam, mu = elastic_lame(mat.E, mat.nu, "strain")     # the 3D pair (plane strain's is the 3D one)
    lam_v, mu_v = viscous_lame(mat.eta1, mat.eta2, mat.viscous_form, dim=3)
    K, C = elasticity_matrices(mesh, basis, [(lam, mu), (lam_v, mu_v)])
    m = lumped_mass(basis, mat.rho)
    f_top, trib_all = unit_face_loads(mesh, basis, vertical=2)

    xd, yd, zd = basis.nodal_dofs
    p = mesh.p
    base_nodes = np.flatnonzero(np.abs(p[2]) < tol)
    left_nodes = np.flatnonzero(np.abs(p[0]) < tol)
    dz = np.abs(p[2, left_nodes] - g.h)
    rod_nodes = left_nodes[dz <= g.rod_band + tol]
    if rod_nodes.size == 0:
        rod_nodes = left_nodes[dz <= dz.min() + tol]
    rod_x = np.sort(xd[rod_nodes])
    friction_nodes = np.setdiff1d(base_nodes, rod_nodes)
    # ordered by x, then y
    friction_nodes = friction_nodes[np.lexsort((p[1, friction_nodes], p[0, friction_nodes]))]
    fixed = [zd[np.intersect1d(base_nodes, rod_nodes)]]
    if g.plane_strain:
        fixed.append(yd)
        base_t = xd[friction_nodes]
        ntan = 1
    else:
        base_t = np.concatenate([xd[friction_nodes], yd[friction_nodes]])
        ntan = 2
    fixed_z_extra = np.unique(np.concatenate(fixed)).astype(np.int64)
    return Block3DOperators(
        mesh=mesh, basis=basis, K=K, C=C, m=m, f_top=f_top, base_x=base_t, base_z=zd[friction_nodes],
        base_nodes=friction_nodes, base_xy=p[:2, friction_nodes].T.copy(), trib=trib_all[xd[friction_nodes]].copy(),
        rod_x=rod_x, fixed_z_extra=fixed_z_extra, n_tangential=ntan, nx=nx, ny=ny, nz=nz, L=L, W=W, H=H,
        lam=lam, mu=mu, lam_v=lam_v, mu_v=mu_v)


def cell_stress(ops: Block3DOperators, u: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
    """Stress at the quadrature points of every cell (elastic, plus viscous when ``v`` is given).

    Parameters
    ----------
    ops : Block3DOperators
        the operators of the mesh.
    u, v : numpy.ndarray
        displacement and (optional) velocity, (ndof,).

    Returns
    -------
    numpy.ndarray
        σ of shape (3, 3, ncells, nqp), units of E.
    """
    def sig(w, lam, mu):
        gu = ops.basis.interpolate(w).grad          # (3, 3, nel, nqp)
        eps = 0.5 * (gu + np.transpose(gu, (1, 0, 2, 3)))
        tr = eps[0, 0] + eps[1, 1] + eps[2, 2]
        return 2.0 * mu * eps + lam * tr[None, None] * np.eye(3)[:, :, None, None]

    s = sig(u, ops.lam, ops.mu)
    if v is not None:
        s = s + sig(v, ops.lam_v, ops.mu_v)
    return s


class SparseFactor:
    """Sparse direct factor of the symmetric positive definite step matrix: what a 3D mesh needs, where a
    banded factor's band grows with the cross-section.

    ``backend = "cholmod"`` (the default): the supernodal Cholesky factor of CHOLMOD through ``cholespy``
    (a self-contained wheel), whose solves are 2.4× faster than SuperLU's at L/H = 4, H/10 (8.3 against
    20 ms; 64 right-hand sides 4.3×) and whose factor takes a quarter of SuperLU's memory at H/20
    (docs/results/solvers_3d.md).  ``"superlu"``: ``scipy.sparse.linalg.splu`` with a minimum-degree
    ordering of AᵀA + A and diagonal pivots, taken when CHOLMOD refuses the matrix (not positive definite).

    Parameters
    ----------
    A : scipy.sparse matrix
        the square matrix to factorise.
    backend : str
        ``"cholmod"`` or ``"superlu"``.
    """

    def __init__(self, A: sp.spmatrix, backend: str = "cholmod"):
        if backend not in ("cholmod", "superlu"):
            raise ValueError(f"backend must be 'cholmod' or 'superlu', got {backend!r}")
        A = sp.csc_matrix(A)
        self.n = A.shape[0]
        self.backend = backend
        if backend == "cholmod":
            from cholespy import CholeskySolverD, MatrixType
            try:
                self._chol = CholeskySolverD(self.n, A.indptr.astype(np.int32), A.indices.astype(np.int32),
                                             np.ascontiguousarray(A.data, dtype=np.float64), MatrixType.CSC)
                return
            except (ValueError, RuntimeError):
                self.backend = "superlu"
        import scipy.sparse.linalg as spla
        self.lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b; ``b`` of shape (n,) or (n, k) (many columns at once), x the same shape."""
        b = np.asarray(b, dtype=np.float64)
        if self.backend == "superlu":
            return self.lu.solve(b)
        b = np.ascontiguousarray(b)
        x = np.empty_like(b)
        self._chol.solve(b, x)
        return x


_CHOLMOD_LOCK = threading.Lock()


class BaseLastCholesky:
    """Supernodal Cholesky factor P A Pᵀ = L Lᵀ (CHOLMOD through ``cvxopt``) of the SPD step matrix with the base
    DOFs ordered last, which makes the condensed base problem a by-product of the factor.

    The ordering is a nested dissection of the interior DOFs by their coordinates
    (:func:`nested_dissection`; AMD when no coordinates are given), then the base DOFs in the order given.
    With the base block last, L = [[L_II, 0], [L_BI, L_BB]], and for the base unit vectors E:

    * the dynamic stiffness of the base is S = (Eᵀ A⁻¹ E)⁻¹ = L_BB L_BBᵀ (:meth:`schur`), read off the
      factor instead of one back-substitution per base DOF;
    * a step's trial base velocities (A⁻¹ b)_B = L_BB⁻ᵀ y_B with y = L⁻¹ P b (:meth:`forward`,
      :meth:`base_trial`): a forward substitution only;
    * the step's solution with the base forces F added, A x = b + E F, is x = Pᵀ L⁻ᵀ (y + [0; L_BB⁻¹ F])
      (:meth:`finish`): a back substitution only.

    A step so costs one forward and one back substitution instead of two full solves.  Building it
    factorises twice (cvxopt gives L out only by converting its factor) and peaks at about twice the
    factor's memory; a kept factor holds the dense L_BB besides S (each nb² doubles).

    Parameters
    ----------
    A : scipy.sparse matrix
        symmetric positive definite (n × n).
    base : numpy.ndarray
        indices of the base DOFs in A, in the order of the condensed problem.
    coords : numpy.ndarray, optional
        (n, 3) coordinates of each DOF's node, for the nested dissection of the interior.

    Raises
    ------
    ArithmeticError
        when CHOLMOD finds A not positive definite (the caller falls back to :class:`SparseFactor`).
    """

    def __init__(self, A: sp.spmatrix, base: np.ndarray, coords: np.ndarray | None = None):
        from cvxopt import amd, cholmod, matrix, spmatrix
        A = sp.csc_matrix(A)
        n = A.shape[0]
        base = np.asarray(base, dtype=np.int64)
        self.n, self.nb = n, base.size
        is_base = np.zeros(n, bool)
        is_base[base] = True
        inter = np.flatnonzero(~is_base)
        if coords is not None:
            # at L/H = 4, W/H = 1, H/10: 6.9 M entries in L against 13.4 M with AMD, forward and back
            # substitution 8.4 against 15.5 ms
            oI = nested_dissection(np.asarray(coords, dtype=np.float64)[inter])
        elif inter.size:
            AII = sp.tril(A[inter][:, inter]).tocoo()
            oI = np.array(amd.order(spmatrix(AII.data, AII.row.astype(np.int32), AII.col.astype(np.int32),
                                             AII.shape)), dtype=np.int64).ravel()
        else:
            oI = np.zeros(0, np.int64)
        self.perm = np.concatenate([inter[oI], base])
        Ap = sp.tril(A[self.perm][:, self.perm]).tocoo()
        Ac = spmatrix(Ap.data, Ap.row.astype(np.int32), Ap.col.astype(np.int32), Ap.shape)
        p = matrix(np.arange(n, dtype=np.int32).tolist(), tc="i")
        # cvxopt's CHOLMOD options are one dict for the process: set, use and restore them under a lock
        # (dask workers may factorise in threads)
        with _CHOLMOD_LOCK:
            saved = dict(cholmod.options)
            try:
                self._factorise(cholmod, matrix, Ac, p, n)
            finally:
                cholmod.options.clear()
                cholmod.options.update(saved)
        self._cholmod = cholmod
        # the factor must keep the given order (the base last): check CHOLMOD's permutation
        q = matrix(np.arange(n, dtype=np.float64))
        cholmod.solve(self._F, q, sys=7)
        if not np.array_equal(np.asarray(q).ravel(), np.arange(n, dtype=np.float64)):
            raise ArithmeticError("CHOLMOD did not keep the given ordering; the base is not last")
        self._buf = matrix(0.0, (n, 1))
        self._y = np.asarray(self._buf).ravel()

    def _factorise(self, cholmod, matrix, Ac, p, n):
        """The two factorisations (one read for L_BB, one kept for solving), with the options set."""
        # supernodal: an L Lᵀ factor (no D); the given ordering only (nmethods 1: CHOLMOD would otherwise also try
        # AMD on the whole matrix and keep the better) and no postordering, so the base stays last
        cholmod.options.update({"supernodal": 2, "postorder": False, "nmethods": 1})
        # cvxopt reads L out only by converting the factor in place (it is then no longer usable for
        # solves): one factor for reading the base block, a second for solving
        F = cholmod.symbolic(Ac, p=p)
        cholmod.numeric(Ac, F)
        L = cholmod.getfactor(F)
        del F
        self.factor_nnz = len(L)
        c0 = n - self.nb
        self.L_BB = np.array(matrix(L[c0:, c0:]))
        del L
        self._F = cholmod.symbolic(Ac, p=p)
        cholmod.numeric(Ac, self._F)

    def _solve_in_place(self, x: np.ndarray, sys: int) -> np.ndarray:
        self._y[:] = x
        self._cholmod.solve(self._F, self._buf, sys=sys)
        return self._y.copy()

    def schur(self) -> np.ndarray:
        """S = L_BB L_BBᵀ: the dense stiffness of the base DOFs with the interior condensed out (base order)."""
        S = self.L_BB @ self.L_BB.T
        return 0.5 * (S + S.T)

    def forward(self, b: np.ndarray) -> np.ndarray:
        """y = L⁻¹ P b (in the factor's order)."""
        return self._solve_in_place(np.asarray(b, dtype=np.float64)[self.perm], 4)

    def base_trial(self, y: np.ndarray) -> np.ndarray:
        """(A⁻¹ b)_B = L_BB⁻ᵀ y_B from y = :meth:`forward` (b)."""
        from scipy.linalg import solve_triangular
        return solve_triangular(self.L_BB, y[self.n - self.nb:], lower=True, trans="T", check_finite=False)

    def finish(self, y: np.ndarray, F_base: np.ndarray) -> np.ndarray:
        """x solving A x = b + E F_base, from y = :meth:`forward` (b)."""
        from scipy.linalg import solve_triangular
        z = y.copy()
        z[self.n - self.nb:] += solve_triangular(self.L_BB, F_base, lower=True, check_finite=False)
        xp = self._solve_in_place(z, 5)
        x = np.empty(self.n)
        x[self.perm] = xp
        return x

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b; ``b`` of shape (n,) or (n, k)."""
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 2:
            return np.column_stack([self.solve(b[:, j]) for j in range(b.shape[1])])
        return self.finish(self.forward(b), np.zeros(self.nb))


def dof_coordinates(ops: "Block3DOperators", dofs: np.ndarray) -> np.ndarray:
    """(len(dofs), 3) coordinates of the node of each DOF in ``dofs``."""
    nd = ops.basis.nodal_dofs
    node_of = np.empty(ops.ndof, dtype=np.int64)
    for c in range(nd.shape[0]):
        node_of[nd[c]] = np.arange(nd.shape[1])
    return ops.mesh.p.T[node_of[np.asarray(dofs)]]


def nested_dissection(coords: np.ndarray, leaf: int = 16) -> np.ndarray:
    """A nested-dissection ordering of points on a tensor grid (George's ordering of a grid): split the
    points at the middle grid plane normal to the longest extent, order the two halves recursively, then
    the plane (the separator); sets of at most ``leaf`` points, or spanning fewer than 3 planes, keep their order.

    Parameters
    ----------
    coords : numpy.ndarray
        (n, d) coordinates; DOFs of one node share its coordinates and so stay together.
    leaf : int
        the size below which a set is not split.

    Returns
    -------
    numpy.ndarray
        a permutation of ``range(n)``: the elimination order.
    """
    X = np.round(np.asarray(coords, dtype=np.float64), 9)
    out = []
    stack = [(np.arange(X.shape[0]), False)]
    while stack:
        idx, emit = stack.pop()
        if emit or idx.size <= leaf:
            out.append(idx)
            continue
        P = X[idx]
        ax = int(np.argmax(P.max(axis=0) - P.min(axis=0)))
        planes = np.unique(P[:, ax])
        if planes.size < 3:
            out.append(idx)
            continue
        mid = planes[planes.size // 2]
        c = P[:, ax]
        # popped last-in first-out: the left half, then the right half, then the separator
        stack += [(idx[c == mid], True), (idx[c > mid], False), (idx[c < mid], False)]
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def factorise_sparse(A: sp.spmatrix, base: np.ndarray | None = None, coords: np.ndarray | None = None):
    """A factor of an SPD sparse matrix with ``.solve(b)``: with ``base`` given, the base-last Cholesky factor
    (:class:`BaseLastCholesky`), whose split solves and Schur complement the stepper uses; otherwise, or
    where CHOLMOD refuses the matrix there, :class:`SparseFactor`.

    Parameters
    ----------
    A : scipy.sparse matrix
        symmetric positive definite.
    base : numpy.ndarray, optional
        the base DOFs of the condensed problem, in its order.
    coords : numpy.ndarray, optional
        (n, 3) coordinates of each DOF's node (the ordering of the interior, :func:`nested_dissection`).

    Returns
    -------
    BaseLastCholesky or SparseFactor
        its factor.
    """
    if base is not None:
        try:
            return BaseLastCholesky(A, base, coords)
        except (ArithmeticError, ImportError):
            # not positive definite, or cvxopt not installed (it is GPL-licensed; a user may leave it out):
            # the plain factor and the condensation from the base unit vectors give the same steps, slower
            pass
    return SparseFactor(A)
