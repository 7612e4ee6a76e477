"""What a run writes besides its records (engine.records): fields.xdmf, the progress line."""
from __future__ import annotations

import ctypes
import errno
import math
import platform
import re
import shutil
import sys
import time
from importlib import metadata
from pathlib import Path

import dolfinx
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from engine import collective, records


def versions() -> dict:
    out = {"python": platform.python_version(), "dolfinx": dolfinx.__version__,
           "petsc": ".".join(map(str, PETSc.Sys.getVersion())), "mpi": MPI.Get_library_version().split("\n")[0].strip()}
    for pkg in ("fenics-basix", "fenics-ufl", "fenics-ffcx", "petsc4py", "mpi4py", "numpy", "dolfinx_mpc",
                "adios4dolfinx"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    try:
        import dolfinx_mpc  # noqa: F401  (version not always in metadata)
        out.setdefault("dolfinx_mpc", "0.9.x")
    except ImportError:
        pass
    out.update(records.source_identity())
    return out


#: free space below which a failed HDF5 write is put down to a full disk
FULL_BYTES = 1 << 20


def quiet_hdf5() -> None:
    """Off: the HDF5 library's own error report (dozens of lines on stderr for one failed
    write) in the HDF5 that dolfinx uses; the failure is reported in one line (IOFailure)."""
    libs = {ln.split()[-1] for ln in open("/proc/self/maps") if re.search(r"/libhdf5(_[a-z]+)?\.so", ln)}
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
            lib.H5Eset_auto2.argtypes = [ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p]
            lib.H5Eset_auto2(0, None, None)   # H5E_DEFAULT, no printing function
        except (OSError, AttributeError):
            pass


class FieldWriter:
    """fields.xdmf (+ .h5): every output field of the scene at the output times.

    The file is created (with the mesh) at the first output time, so that a segment that writes
    no field leaves no file; it is reopened in append mode for each output time and closed
    again, so that what has been written is complete on disk (HDF5 metadata flushed) if the
    run is killed later. A write that fails on any rank is an IOFailure on every rank."""

    def __init__(self, comm, path: Path, mesh):
        self.comm, self.path, self.mesh = comm, Path(path), mesh
        self.created = False
        quiet_hdf5()

    def _write(self, fields: dict, t: float) -> None:
        try:
            with dolfinx.io.XDMFFile(self.comm, str(self.path), "a" if self.created else "w") as f:
                if not self.created:
                    f.write_mesh(self.mesh)
                for fn in fields.values():
                    f.write_function(fn, t)
        except RuntimeError as e:   # HDF5 does not say why: a full disk is the usual reason
            free = shutil.disk_usage(self.path.parent).free
            if free < FULL_BYTES:
                raise OSError(errno.ENOSPC, f"No space left on device ({free} bytes free; {e})",
                              str(self.path.with_suffix(".h5"))) from None
            raise

    def write(self, fields: dict, t: float) -> None:
        collective.agree(self.comm, f"writing {self.path.with_suffix('.h5')}", self._write, fields, t)
        self.created = True

    def close(self):
        pass


class Progress:
    """One line per report, from rank 0 only; silent when quiet.

    The time to go is rough: the recent rate of progress in log(t) (adaptive steps grow
    roughly geometrically) or in t, whichever predicts the earlier end."""

    def __init__(self, comm, t0: float, t_end: float, quiet: bool, every_seconds: float = 1.0):
        self.on = comm.rank == 0 and not quiet
        self.t0, self.t_end = t0, t_end
        self.start = time.perf_counter()
        self.last = -1e9
        self.every = every_seconds
        self.history = []   # (wall, t) of recent reports

    def _eta(self, now, t):
        self.history = [(w, s) for w, s in self.history if now - w < 10 * self.every] + [(now, t)]
        (w0, s0), (w1, s1) = self.history[0], self.history[-1]
        if w1 - w0 <= 0 or s1 <= s0:
            return float("nan")
        lin = (self.t_end - s1) / ((s1 - s0) / (w1 - w0))
        if s0 > 0:
            log = (math.log(self.t_end) - math.log(s1)) / ((math.log(s1) - math.log(s0)) / (w1 - w0))
            return min(lin, log)
        return lin

    def step(self, t, dt, step, newton, rejected, force=False):
        now = time.perf_counter()
        if not self.on or (not force and now - self.last < self.every):
            return
        self.last = now
        wall = now - self.start
        eta = self._eta(now, t)
        eta_s = f"{eta:6.1f} s" if math.isfinite(eta) else "   ?"
        print(f"t = {t:.4e}  dt = {dt:.2e}  step {step:6d}  newton {newton:6d}  "
              f"rejected {rejected:4d}  wall {wall:6.1f} s  to go ~{eta_s}", flush=True)

    def message(self, text):
        if self.on:
            print(text, flush=True)


def command_line() -> str:
    return " ".join(sys.argv)
