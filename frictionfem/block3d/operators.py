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

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
# Mesh: the annotation of the fields shared with the 2D operators (the dataclass signature resolves it here)
from skfem import Basis, ElementHex1, ElementVector, Mesh, MeshHex, asm  # noqa: F401
from skfem.models.elasticity import linear_elasticity

from ..block.operators import NodalDofs, elastic_lame, lumped_mass, mesh_divisions, unit_face_loads, viscous_lame

__all__ = ["Block3DOperators", "build_operators", "mesh_divisions_3d", "cell_stress", "SparseFactor",
           "factorise_sparse"]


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


def factorise_sparse(A: sp.spmatrix) -> SparseFactor:
    """A solver object with ``.solve(b)`` for an SPD sparse matrix (:class:`SparseFactor`).

    Parameters
    ----------
    A : scipy.sparse matrix
        symmetric positive definite.

    Returns
    -------
    SparseFactor
        its factor.
    """
    return SparseFactor(A)
