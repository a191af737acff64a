"""1D effective model: a viscoelastic sheet on a rigid substrate with local friction (see docs/oned.md)."""
