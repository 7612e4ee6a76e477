"""MUMPS's dense fronts run on an optimised BLAS (docker/packages.txt: libopenblas0-serial),
not on netlib's reference BLAS, which Debian installs by default: measured on the cavity-2d box
(5 steps from t = 9.06e-4, 1 rank), 8.0 s per factorisation with netlib, 1.47 s with OpenBLAS,
the whole window 65 s against 37 s (docs/cavity-notes.md, "The cost")."""
from pathlib import Path

import numpy as np
from petsc4py import PETSc


def _loaded(name: str) -> set:
    return {line.split()[-1] for line in Path("/proc/self/maps").read_text().splitlines() if name in line}


def test_mumps_factorises_on_openblas():
    n = 200
    A = PETSc.Mat().createAIJ([n, n], nnz=3, comm=PETSc.COMM_SELF)
    for i in range(n):
        A.setValue(i, i, 4.0)
        if i:
            A.setValue(i, i - 1, -1.0)
            A.setValue(i - 1, i, -1.0)
    A.assemble()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    b, x = A.createVecs()
    b.set(1.0)
    ksp.solve(b, x)
    r = b.duplicate()
    A.mult(x, r)
    assert np.allclose(r.getArray(), 1.0)
    blas = _loaded("libblas.so") | _loaded("libopenblas")
    assert blas and all("openblas" in p for p in blas), blas
