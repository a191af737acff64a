"""Granular scale: soft-sphere contact force schemes and binary impacts.

After J. Schäfer, S. Dippel & D. E. Wolf, "Force schemes in simulations of granular materials",
J. Phys. I France 6, 5–20 (1996); physics, reconstructed equations and numerics in
docs/granular_forces.md.

Python API::

    from frictionfem.granular import forces, theory
    from frictionfem.granular.impact import model as impact
    g = impact.Grains(radius=3e-3, mass=1.48e-4, inertia="sphere")
    law = forces.linear_from_restitution(0.87, 1e-5, g.m_eff)          # k_n, γ_n from eqs. (3)-(4)
    r = impact.binary_impact(law, forces.coulomb_law(0.25), g, v=1.0, sin_gamma=0.5)
    r.e_n, r.t_n, r.psi_i, r.psi_f, r.e_t, r.e

Shared modules: :mod:`.forces` (the laws: numba scalar kernels, per-contact history, vectorised
wrappers), :mod:`.integrators` (compiled Gear 5th order and velocity Verlet: binary impact, 1D
column), :mod:`.events` (slip events, power-law fits), :mod:`.theory` (closed forms).  The two
models are packages of the same shape (config, model, run, cli): :mod:`.impact` (binary impacts,
``frictionfem impact``) and :mod:`.shear` (the sheared layer, ``frictionfem shear``).

For a many-grain DEM (as :mod:`.shear` does): keep one history row ``h`` of length ``forces.N_HISTORY`` per
contact (zeros when it opens), call ``forces.normal_force_kernel(code, p, xi, xidot, h, h_out)``
then ``forces.tangential_force_kernel(code, p, vs, fn, dzeta, f_stick, h, h_out)`` each step with
the packed ``law.code``/``law.params``, and commit ``h_out`` after the step.
"""
