"""bench accuracy when its reference run did not complete: a clear error and no table, not a
crash reading a reference that is not there (session 19: the bench interrupted in its reference
run failed building its table)."""
from mpi4py import MPI

import solver.bench as bench


def _rows(statuses):
    def run_members(members, outdir, ranks_per_run=1, comm=None, quiet=False):
        return [{"member": name, "status": st} for (name, _), st in zip(members, statuses)]
    return run_members


def test_an_interrupted_reference_is_reported_not_read(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_members", _rows(["exit 143"]))
    code = bench.accuracy("gas-liquid", [1e-3], [], tmp_path, 1, True, comm=MPI.COMM_SELF)
    assert code == 1
    err = capsys.readouterr().err
    assert "reference run did not complete (exit 143)" in err and "resumes" in err
    assert not (tmp_path / "work_precision.csv").exists()


def test_a_reference_never_reached_is_reported(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "run_members", _rows([]))
    assert bench.accuracy("gas-liquid", [1e-3], [], tmp_path, 1, True, comm=MPI.COMM_SELF) == 1
    assert "did not complete (not run)" in capsys.readouterr().err
