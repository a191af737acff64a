"""The 2D viscoelastic block (``frictionfem run``): config, operators, base solve, steppers, observables, run."""
