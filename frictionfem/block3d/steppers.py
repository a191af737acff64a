"""The implicit integrator of the 3D block: the 2D block's :class:`~frictionfem.block.steppers.ImplicitStepper`
(its step-size ladder, controller, BDF2 / θ update and exact-stick condensation), with what
differs in 3D swapped in:

* the step matrix is factorised by a sparse Cholesky factor with the base DOFs ordered last
  (:func:`.operators.factorise_sparse`, :class:`.operators.BaseLastCholesky`): the band of a 3D mesh grows
  with its cross-section, and with the base last the condensed base stiffness is read off the factor and a
  step's two solves become one forward and one back substitution;
* the base DOFs are [tangential (x, y); normal] per friction node (:class:`.operators.Block3DOperators`)
  and the condensed base solve is the vector friction solve (:func:`.interface.solve_vector_interface`);
* F_N = P_ext·L·W (total forces);
* every step takes the numpy path of :meth:`~frictionfem.block.steppers.ImplicitStepper.step`
  (the compiled kernels of the 2D block assume one tangential DOF per base node).

The controller's switch count is over base nodes (one state per node); the slip velocities it
compares are the tangential components.
"""

from __future__ import annotations

from ..block.interface import TensileContact
from ..block.steppers import ImplicitStepper, Loading
from .interface import solve_vector_interface
from .operators import dof_coordinates, factorise_sparse

__all__ = ["ImplicitStepper3D", "Loading"]


class ImplicitStepper3D(ImplicitStepper):
    """Adaptive implicit BDF2 (or θ-scheme) of the 3D block with exact stick (see the module docstring).

    Parameters
    ----------
    ops : frictionfem.block3d.operators.Block3DOperators
        the operators.
    cfg : frictionfem.block3d.config.Config
        the validated configuration.
    loading : Loading
        the time programme.
    """

    fused = False
    factorise = staticmethod(factorise_sparse)
    base_solve = staticmethod(solve_vector_interface)

    def _factorise(self, A_FF, bl):
        """The base-last Cholesky factor (:func:`.operators.factorise_sparse` with the base DOFs): its Schur
        complement is the condensed base stiffness, and a step needs one forward and one back substitution."""
        if getattr(self, "_coords_F", None) is None:
            # for the nested-dissection ordering of the interior
            self._coords_F = dof_coordinates(self.ops, self.F)
        return self.factorise(A_FF, bl, self._coords_F)

    def normal_load(self) -> float:
        """F_N = P_ext·L·W, the total nominal normal load."""
        g = self.cfg.geometry
        return self.cfg.loading.P_ext * g.L * g.W

    def step(self, k, t, u, v, u_prev, v_prev, v0, s0, Ku=None, Ku_prev=None):
        """One step of size dt_max·2⁻ᵏ by the numpy path of the 2D step (``Ku`` and ``Ku_prev`` are not used).

        Parameters
        ----------
        k : int
            ladder level.
        t : float
            time at the start of the step.
        u, v, u_prev, v_prev : numpy.ndarray
            the state and the state one step back.
        v0 : numpy.ndarray
            warm start of the base solve: the tangential base velocities (component-major).
        s0 : numpy.ndarray
            the base states per node.
        Ku, Ku_prev : numpy.ndarray or None
            ignored.

        Returns
        -------
        dict
            the new state and the step's forces, as the 2D step returns it.
        """
        return super().step(k, t, u, v, u_prev, v_prev, v0, s0)

    def _tensile(self, i, N, t1):
        """Raise :class:`TensileContact` for base node i (bilateral contact, N[i] < 0)."""
        x, y = self.ops.base_xy[i]
        raise TensileContact(
            f"base normal force turned tensile at (x, y) = ({x:.4g}, {y:.4g}) "
            f"(p = {N[i] / self.ops.trib[i]:.3g} at t = {t1:.6g}); u_z = 0 would need adhesion there. "
            "Set friction.contact = 'unilateral' to let the base lift off, or lower geometry.h.")
