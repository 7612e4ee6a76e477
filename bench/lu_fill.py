"""The size of MUMPS' LU factor on cavity-2d's sparsity, against a low-order operator on the same nodes:
would a Q1 preconditioner on the Q3 node lattice solve faster than the Q3 Jacobian's LU?

The sparsity only, no physics: a periodic square of n x n Q3 cells (3n x 3n nodes) and of 3n x 3n
Q1 cells on the same nodes, every one of `fields` unknowns per node coupled to every other within
a cell (an upper bound on cavity-2d's pattern: its 8 fields, the box's real factor has 48 M
entries). Random entries with a dominant diagonal, so the factorisation needs no pivoting and its
size is that of the ordering alone. Prints per MUMPS ordering (ICNTL(7): 0 AMD, 2 AMF, 4 PORD,
6 QAMD; Debian's MUMPS has no METIS or SCOTCH) the factor's entries (INFOG(29)), the
factorisation's flops (RINFOG(3)) and the wall time of a factorisation and of a solve.

    run/env python3 bench/lu_fill.py [--cells 32] [--fields 8]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp


def pattern(cells: int, degree: int, fields: int) -> sp.csr_matrix:
    """The node-to-node coupling of a periodic square of cells x cells Lagrange cells of `degree`
    (every node of a cell with every other), each node carrying `fields` coupled unknowns."""
    n = cells * degree
    local = np.array([(i, j) for j in range(degree + 1) for i in range(degree + 1)])
    rows, cols = [], []
    for cy in range(cells):
        for cx in range(cells):
            nodes = (cx * degree + local[:, 0]) % n + n * ((cy * degree + local[:, 1]) % n)
            r, c = np.meshgrid(nodes, nodes, indexing="ij")
            rows.append(r.ravel())
            cols.append(c.ravel())
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    nodes = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n * n, n * n)).tocsr()
    nodes.data[:] = 1.0
    return sp.kron(nodes, np.ones((fields, fields)), format="csr")


def factor(A: sp.csr_matrix, ordering: int) -> dict:
    """MUMPS' LU of A (random entries, diagonal 200) with ICNTL(7) = ordering: entries, flops, times."""
    from petsc4py import PETSc
    rng = np.random.default_rng(0)
    A = A.copy()
    A.data = rng.uniform(-1.0, 1.0, A.data.size)
    A = (A + 200.0 * sp.identity(A.shape[0])).tocsr()
    M = PETSc.Mat().createAIJ(size=A.shape, csr=(A.indptr, A.indices, A.data), comm=PETSc.COMM_SELF)
    M.assemble()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(M)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType("mumps")
    pc.setFactorSetUpSolverType()
    pc.getFactorMatrix().setMumpsIcntl(7, ordering)
    x, b = M.createVecs()
    b.setRandom()
    t0 = time.perf_counter()
    ksp.setUp()
    t_factor = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(10):
        ksp.solve(b, x)
    F = pc.getFactorMatrix()
    entries = F.getMumpsInfog(29)          # negative: millions of entries
    return {"n": A.shape[0], "nnz": A.nnz, "entries": entries if entries > 0 else -entries * 1e6,
            "flops": F.getMumpsRinfog(3), "factor_s": t_factor, "solve_s": (time.perf_counter() - t0) / 10}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=32, help="Q3 cells per side (cavity-2d: 32)")
    ap.add_argument("--fields", type=int, default=8, help="unknowns per node (cavity-2d: 8)")
    args = ap.parse_args(argv)
    for ordering in (0, 2, 4, 6):
        for degree, cells in ((3, args.cells), (1, 3 * args.cells)):
            r = factor(pattern(cells, degree, args.fields), ordering)
            print(f"Q{degree} {cells:3d}^2 cells, ICNTL(7) = {ordering}: {r['n']} unknowns, "
                  f"{r['nnz'] / 1e6:.2f} M entries, factor {r['entries'] / 1e6:.1f} M entries, "
                  f"{r['flops']:.2e} flops, factorisation {r['factor_s']:.2f} s, solve {1e3 * r['solve_s']:.1f} ms",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
