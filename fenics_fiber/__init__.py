"""fenics_fiber: random fibrous matrices of geometrically exact beams around a contracting
inclusion, built on FEniCSx (dolfinx)."""
__version__ = "0.1.0"
