"""Vectorised pointwise evaluation of UFL expressions of a few scalar symbols.

The symbols are DG0 functions on a small serial interval mesh; an expression of them is
compiled once by FFCx (dolfinx.fem.Expression) and evaluated for whole arrays of symbol
values, a chunk of `size` values at a time. This is how the analyses evaluate quantities
derived from the solver's own free energy without retyping them.
"""
from __future__ import annotations

import dolfinx
import numpy as np
from mpi4py import MPI


class Batch:
    def __init__(self, n_symbols: int, size: int = 4096):
        self.size = size
        self.mesh = dolfinx.mesh.create_interval(MPI.COMM_SELF, size, [0.0, 1.0])
        self.V = dolfinx.fem.functionspace(self.mesh, ("DG", 0))
        self.symbols = [dolfinx.fem.Function(self.V) for _ in range(n_symbols)]
        self.cells = np.arange(size, dtype=np.int32)
        self.zero = dolfinx.fem.Function(self.V)   # a genuine zero coefficient (never simplified away)

    def compile(self, expr) -> dolfinx.fem.Expression:
        return dolfinx.fem.Expression(expr + self.zero, self.V.element.interpolation_points())

    def __call__(self, compiled, *values) -> np.ndarray:
        arrays = np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in values])
        shape = arrays[0].shape
        flat = [a.ravel() for a in arrays]
        out = np.empty(flat[0].size)
        for start in range(0, out.size, self.size):
            stop = min(start + self.size, out.size)
            for sym, a in zip(self.symbols, flat):
                sym.x.array[: stop - start] = a[start:stop]
                sym.x.array[stop - start:] = a[start]      # keep unused cells at a valid state
            out[start:stop] = compiled.eval(self.mesh, self.cells)[: stop - start, 0]
        return out.reshape(shape)

    def function(self, expr):
        """A numpy-vectorised callable f(*symbol_values) for expr."""
        compiled = self.compile(expr)
        return lambda *values: self(compiled, *values)
