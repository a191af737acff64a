"""The 3D viscoelastic block with a 2D frictional interface (frictionfem.block3d.run)."""
