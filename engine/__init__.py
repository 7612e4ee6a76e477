"""The engine: meshes, the discrete problem, PETSc time stepping, the time loop, checkpoints,
output and records. It knows PETSc, MPI and files, nothing of the constitutive laws (forms/)
and nothing of the commands (solver/)."""
