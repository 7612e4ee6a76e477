"""UFL forms of the model: the free energy (energy.py) and its 1D reduction (uniaxial.py).

Nothing in this package knows about PETSc, files or the command line.
"""
