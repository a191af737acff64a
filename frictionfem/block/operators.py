"""Finite-element operators of the 2D block (scikit-fem): mesh, K, C, M, loads, DOF maps.

The block occupies 0 ≤ x ≤ L, 0 ≤ z ≤ H and is meshed with bilinear quadrilaterals (Q1)
of size ``mesh.element_size`` (rounded so that whole elements fit L and H).  With
``mesh.z_growth`` > 1 the mesh is graded in z (:func:`z_nodes`): uniform at element_size up to
``mesh.z_fine``, then each element row taller by that factor, up to ``mesh.max_aspect`` ×
element_size.  The columns (x) stay uniform, so the base nodes are the same as on the uniform mesh.

Material (Kelvin–Voigt)
-----------------------
σ = C:ε + σ_v with the elastic part plane strain (default, λ = Eν/((1+ν)(1−2ν)),
μ = E/(2(1+ν))) or plane stress (λ* = Eν/(1−ν²)), and the viscous stress

``viscous_form = "deviatoric"`` (default)
    σ_v = η1 (∇v + ∇vᵀ − (2/d)(∇·v) I) + η2 (∇·v) I, with d = 2,
    i.e. a "viscous Lamé pair" μ_v = η1, λ_v = η2 − η1;
``viscous_form = "deviatoric3d"``
    the same deviatoric form with d = 3 (as in the 3D block), λ_v = η2 − (2/3) η1: the 2D block
    is then the plane-strain limit of the 3D one;
``viscous_form = "full"``
    σ_v = η1 (∇v + ∇vᵀ) + η2 (∇·v) I, i.e. μ_v = η1, λ_v = η2.

Hence C is the elasticity operator with (λ_v, μ_v).  Mass is lumped (row sums of the
consistent ρ-mass, all positive for Q1), the same for the explicit and implicit
integrators, so momentum and kinetic energy are simple sums.

Boundary pieces
---------------
* top (z = H): uniform normal pressure P_ext, no shear: nodal loads ``f_top`` for P_ext = 1;
* base (z = 0): u_z = 0 on every base node; the x-DOFs of the base carry friction;
  ``trib`` are the tributary lengths (∫ of the nodal shape function along the base);
* rod: the trailing-face (x = 0) nodes with |z − h| ≤ rod_band (at least the one nearest
  to h) have u_x = U(t) prescribed and u_z free.  F_T is their summed reaction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import Basis, BilinearForm, ElementQuad1, ElementVector, FacetBasis, LinearForm, Mesh, MeshQuad, asm
from skfem.helpers import dot
from skfem.models.elasticity import linear_elasticity


@dataclass
class NodalDofs:
    """The operators and DOF maps every block has, 2D (:class:`BlockOperators`) or 3D
    (:class:`frictionfem.block3d.operators.Block3DOperators`): d DOFs per mesh node in scikit-fem's
    interleaved numbering, u_x first and the vertical u_z last."""

    mesh: Mesh
    basis: Basis
    K: sp.csr_matrix
    C: sp.csr_matrix
    m: np.ndarray            # lumped mass per DOF
    f_top: np.ndarray        # nodal load of a unit top pressure (z-components, negative)
    base_x: np.ndarray       # tangential DOFs of the friction nodes
    base_z: np.ndarray       # z-DOFs of the same nodes

    @property
    def ndof(self) -> int:
        """Number of degrees of freedom: d (u_x, …, u_z) per mesh node."""
        return self.K.shape[0]

    @property
    def x_dofs(self) -> np.ndarray:
        """Indices of the u_x degrees of freedom, one per mesh node (node order of ``mesh.p``)."""
        return self.basis.nodal_dofs[0]

    @property
    def z_dofs(self) -> np.ndarray:
        """Indices of the u_z degrees of freedom, one per mesh node (node order of ``mesh.p``)."""
        return self.basis.nodal_dofs[-1]

    @property
    def points(self) -> np.ndarray:
        """Node coordinates, shape (n_nodes, d), in units of H."""
        return self.mesh.p.T

    def nodal(self, vec: np.ndarray) -> np.ndarray:
        """A DOF vector (ndof,) as one row per mesh node, (n_nodes, d)."""
        return vec[self.basis.nodal_dofs].T


@dataclass
class BlockOperators(NodalDofs):
    """Everything the steppers need, in global DOF numbering (scikit-fem's interleaved): the fields of
    :class:`NodalDofs` (``mesh`` a MeshQuad; ``base_x`` the x-DOFs of the friction nodes, ordered by x;
    ``base_z`` their z-DOFs, u_z = 0), then the 2D block's own."""

    base_xcoord: np.ndarray  # x of the friction nodes
    trib: np.ndarray         # tributary length of each friction node
    rod_x: np.ndarray        # x-DOFs pushed by the rod
    fixed_z_extra: np.ndarray  # base z-DOFs of base nodes that are rod nodes (h = 0 case)
    nx: int
    nz: int
    L: float
    H: float
    lam: float
    mu: float

    @property
    def min_element_height(self) -> float:
        """The smallest element height: H/nz on a uniform mesh, the base layer's on a graded one."""
        z = np.unique(self.mesh.p[1])
        dz = np.diff(z)
        if np.ptp(dz) <= 1e-9 * self.H:
            return self.H / self.nz
        return float(np.min(dz))

    @property
    def cells(self) -> np.ndarray:
        """Quads as (ncells, 4) node indices, counter-clockwise (as VTK expects)."""
        c = self.mesh.t.T
        p = self.mesh.p
        x, z = p[0, c], p[1, c]
        area2 = np.sum(x * np.roll(z, -1, axis=1) - np.roll(x, -1, axis=1) * z, axis=1)
        return np.where((area2 < 0)[:, None], c[:, ::-1], c)


def elastic_lame(E: float, nu: float, plane: str) -> tuple[float, float]:
    """2D Lamé pair for plane strain or plane stress."""
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    if plane == "stress":
        lam = 2.0 * lam * mu / (lam + 2.0 * mu)
    elif plane != "strain":
        raise ValueError(f"material.plane must be 'strain' or 'stress', got {plane!r}")
    return lam, mu


def viscous_lame(eta1: float, eta2: float, form: str, dim: int = 2) -> tuple[float, float]:
    """(λ_v, μ_v) of the viscous stress, see the module docstring.

    Parameters
    ----------
    eta1, eta2 : float
        shear and bulk (second) viscosities.
    form : str
        ``"deviatoric"`` (λ_v = η2 − (2/d) η1 with d = ``dim``), ``"deviatoric3d"`` (the d = 3
        form whatever ``dim``: λ_v = η2 − (2/3) η1) or ``"full"`` (λ_v = η2).
    dim : int
        the dimension d of the deviatoric projection: 2 (the 2D block, default) or 3.

    Returns
    -------
    tuple of float
        (λ_v, μ_v), with μ_v = η1.
    """
    if form == "deviatoric":
        if dim == 2:
            return eta2 - eta1, eta1
        if dim == 3:
            return eta2 - (2.0 / 3.0) * eta1, eta1
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    if form == "deviatoric3d":
        return eta2 - (2.0 / 3.0) * eta1, eta1
    if form == "full":
        return eta2, eta1
    raise ValueError(f"material.viscous_form must be 'deviatoric', 'deviatoric3d' or 'full', got {form!r}")


def mesh_divisions(L: float, H: float, element_size: float) -> tuple[int, int]:
    """Elements along x and z for a block L × H meshed with squares of side about ``element_size``.

    Parameters
    ----------
    L, H : float
        block length and height (units of H).
    element_size : float
        target element side (units of H).

    Returns
    -------
    tuple of int
        (nx, nz), each the nearest integer to L/element_size, H/element_size and at least 1.
    """
    nx = max(1, int(round(L / element_size)))
    nz = max(1, int(round(H / element_size)))
    return nx, nz


def z_nodes(H: float, element_size: float, z_fine: float = 0.0, growth: float = 1.0,
            max_aspect: float = 1.0) -> np.ndarray:
    """The z-coordinates of the mesh rows: uniform (``round(H/element_size)`` rows) when ``growth``
    is 1; otherwise rows of height h₀ (``element_size`` rounded so that whole rows fill ``z_fine``)
    up to ``z_fine``, then heights h₀·growthᵏ capped at ``max_aspect``·h₀, the rows above ``z_fine``
    stretched by one common factor so that the last node is at ``H`` exactly.

    Parameters
    ----------
    H, element_size, z_fine : float
        block height, base-layer element size and base-layer height (units of H).
    growth : float
        ratio of successive element heights above ``z_fine`` (>= 1).
    max_aspect : float
        largest element height over h₀.

    Returns
    -------
    numpy.ndarray
        increasing z from 0 to H.
    """
    if growth <= 1.0 or z_fine >= H:
        _, nz = mesh_divisions(1.0, H, element_size)
        return np.linspace(0.0, H, nz + 1)
    n0 = max(1, int(round(z_fine / element_size)))
    h0 = z_fine / n0
    z = list(np.linspace(0.0, z_fine, n0 + 1))
    dz = h0
    while z[-1] < H - 1e-9 * H:
        dz = min(dz * growth, max_aspect * h0)
        z.append(z[-1] + dz)
    z = np.asarray(z)
    if z.size > n0 + 2 and (z[-1] - H) > 0.5 * (z[-1] - z[-2]):
        z = z[:-1]        # drop a last row that overshoots H by more than half its height
    z[n0:] = z_fine + (z[n0:] - z_fine) * (H - z_fine) / (z[-1] - z_fine)
    z[-1] = H
    return z


def lumped_mass(basis: Basis, rho: float) -> np.ndarray:
    """The lumped mass per DOF: the row sums of the consistent ρ-mass of ``basis``.

    Parameters
    ----------
    basis : skfem.Basis
        a vector basis (2D or 3D).
    rho : float
        mass density.

    Returns
    -------
    numpy.ndarray
        (ndof,) masses, all positive for the bilinear quad and the trilinear hex.
    """
    @BilinearForm
    def mass(u, v, w):
        return rho * dot(u, v)

    return np.asarray(asm(mass, basis).sum(axis=1)).ravel()


def unit_face_loads(mesh, basis: Basis, vertical: int) -> tuple[np.ndarray, np.ndarray]:
    """The nodal loads of a unit pressure on the top face and of a unit x-traction on the base.

    Parameters
    ----------
    mesh : skfem.Mesh
        with the boundaries ``"top"`` and ``"bottom"``.
    basis : skfem.Basis
        its vector basis.
    vertical : int
        the component of the vertical (z) direction: 1 in 2D, 2 in 3D.

    Returns
    -------
    tuple of numpy.ndarray
        (f_top, trib_all), each (ndof,): f_top the top loads (z-components, negative), trib_all at the
        base x-DOFs the tributary length (2D) or area (3D) of each base node.
    """
    @LinearForm
    def unit_pressure(v, w):
        return -v[vertical]

    f_top = asm(unit_pressure, FacetBasis(mesh, basis.elem, facets=mesh.boundaries["top"]))

    @LinearForm
    def unit_x(v, w):
        return v[0]

    return f_top, asm(unit_x, FacetBasis(mesh, basis.elem, facets=mesh.boundaries["bottom"]))


def build_operators(cfg) -> BlockOperators:
    """Assemble the block's operators from a validated :class:`frictionfem.block.config.Config`
    (its mesh as ``solver.accuracy`` resolves it: :func:`frictionfem.block.accuracy.resolve`)."""
    from .accuracy import resolve
    cfg = resolve(cfg)
    g, mat, msh = cfg.geometry, cfg.material, cfg.mesh
    L, H = g.L, g.H
    nx, _ = mesh_divisions(L, H, msh.element_size)
    zs = z_nodes(H, msh.element_size, msh.z_fine, msh.z_growth, msh.max_aspect)
    nz = zs.size - 1
    mesh = MeshQuad.init_tensor(np.linspace(0.0, L, nx + 1), zs)
    tol = 1e-9 * max(L, H)
    mesh = mesh.with_boundaries({
        "bottom": lambda x: np.abs(x[1]) < tol,
        "top": lambda x: np.abs(x[1] - H) < tol,
    })
    basis = Basis(mesh, ElementVector(ElementQuad1()))

    lam, mu = elastic_lame(mat.E, mat.nu, mat.plane)
    lam_v, mu_v = viscous_lame(mat.eta1, mat.eta2, mat.viscous_form)
    K = asm(linear_elasticity(lam, mu), basis).tocsr()
    C = asm(linear_elasticity(lam_v, mu_v), basis).tocsr()

    m = lumped_mass(basis, mat.rho)
    f_top, trib_all = unit_face_loads(mesh, basis, vertical=1)

    xd, zd = basis.nodal_dofs
    p = mesh.p
    base_nodes = np.flatnonzero(np.abs(p[1]) < tol)
    base_nodes = base_nodes[np.argsort(p[0, base_nodes])]

    left_nodes = np.flatnonzero(np.abs(p[0]) < tol)
    dz = np.abs(p[1, left_nodes] - g.h)
    rod_nodes = left_nodes[dz <= g.rod_band + tol]
    if rod_nodes.size == 0:
        rod_nodes = left_nodes[[int(np.argmin(dz))]]
    rod_x = np.sort(xd[rod_nodes])

    friction_nodes = np.setdiff1d(base_nodes, rod_nodes, assume_unique=False)
    friction_nodes = friction_nodes[np.argsort(p[0, friction_nodes])]
    base_x = xd[friction_nodes]
    base_z = zd[friction_nodes]
    fixed_z_extra = zd[np.intersect1d(base_nodes, rod_nodes)]

    return BlockOperators(
        mesh=mesh, basis=basis, K=K, C=C, m=m, f_top=f_top,
        base_x=base_x, base_z=base_z, base_xcoord=p[0, friction_nodes].copy(),
        trib=trib_all[base_x].copy(), rod_x=rod_x, fixed_z_extra=fixed_z_extra,
        nx=nx, nz=nz, L=L, H=H, lam=lam, mu=mu,
    )


def cell_gradient_operator(ops: BlockOperators) -> sp.csr_matrix:
    """Sparse (4·n_cells × ndof) map from a nodal field to the cell means (over the
    quadrature points) of its gradient, rows ordered [∂x u_x, ∂z u_x, ∂x u_z, ∂z u_z] × cells.
    Built once per mesh and cached on ``ops``: a snapshot's stresses are then four sparse
    products instead of an interpolation at every quadrature point."""
    G = getattr(ops, "_cell_grad", None)
    if G is not None:
        return G
    basis = ops.basis
    nel = basis.nelems
    rows, cols, vals = [], [], []
    cells = np.arange(nel)
    for i, phi in enumerate(basis.basis):
        g = phi[0].grad.mean(axis=-1)            # (2, 2, nel): component, derivative, cell
        dofs = basis.element_dofs[i]
        for c in range(2):
            for dd in range(2):
                rows.append((2 * c + dd) * nel + cells)
                cols.append(dofs)
                vals.append(g[c, dd])
    G = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(4 * nel, basis.N))
    object.__setattr__(ops, "_cell_grad", G)
    return G


def stresses(ops: BlockOperators, u: np.ndarray, v: np.ndarray | None, cfg) -> dict[str, np.ndarray]:
    """Nodal (quadrature points → cell means → node means) stress components σ_xx, σ_zz,
    σ_xz, σ_yy (elastic + viscous; plane strain σ_yy = λ tr ε + λ_v tr ε̇, plane stress 0)
    and the von Mises stress."""
    G = cell_gradient_operator(ops)
    nel = ops.basis.nelems
    lam, mu = ops.lam, ops.mu
    gu = (G @ u).reshape(2, 2, nel)
    eps = 0.5 * (gu + np.transpose(gu, (1, 0, 2)))
    tr = eps[0, 0] + eps[1, 1]
    sxx = 2 * mu * eps[0, 0] + lam * tr
    szz = 2 * mu * eps[1, 1] + lam * tr
    sxz = 2 * mu * eps[0, 1]
    # out of plane: plane strain σ_yy = λ tr ε (+ λ_v tr ε̇), plane stress σ_yy = 0
    syy = lam * tr if cfg.material.plane == "strain" else np.zeros_like(tr)
    if v is not None:
        lam_v, mu_v = viscous_lame(cfg.material.eta1, cfg.material.eta2, cfg.material.viscous_form)
        gv = (G @ v).reshape(2, 2, nel)
        er = 0.5 * (gv + np.transpose(gv, (1, 0, 2)))
        trr = er[0, 0] + er[1, 1]
        sxx = sxx + 2 * mu_v * er[0, 0] + lam_v * trr
        szz = szz + 2 * mu_v * er[1, 1] + lam_v * trr
        sxz = sxz + 2 * mu_v * er[0, 1]
        if cfg.material.plane == "strain":
            syy = syy + lam_v * trr
    cell = {"sxx": sxx, "szz": szz, "sxz": sxz, "syy": syy}
    sx, sz, sy, txz = cell["sxx"], cell["szz"], cell["syy"], cell["sxz"]
    vm = np.sqrt(0.5 * ((sx - sz) ** 2 + (sz - sy) ** 2 + (sy - sx) ** 2) + 3 * txz ** 2)
    cell["von_mises"] = vm
    # cell → node averaging
    t = ops.mesh.t
    nn = ops.mesh.p.shape[1]
    cnt = np.bincount(t.ravel(), minlength=nn).astype(float)
    out = {}
    for k, a in cell.items():
        out[k] = np.bincount(t.ravel(), weights=np.repeat(a[None, :], 4, axis=0).ravel(), minlength=nn) / cnt
    return out
