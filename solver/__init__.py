"""The solver: PETSc, MPI, I/O and the command line (python -m solver). No constitutive law lives here."""
