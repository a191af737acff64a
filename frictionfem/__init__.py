"""frictionfem: why Amontons' law of friction breaks down, from junctions to blocks."""

__version__ = "0.1.0"
