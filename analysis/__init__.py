"""Analyses that need no mesh: the sharp-interface reference and the linear stability
analysis. They evaluate expressions derived from the same UFL free energy (forms/) pointwise."""
