"""Which code made a run's numbers: summary.json's versions name the commit and a hash of the
sources (engine.records.source_identity), read from a tree laid out by hand; a study re-run
warns of the kept members that other code computed (solver.studies.check_kept)."""
import pytest
from mpi4py import MPI

from engine.output import versions
from engine.records import source_identity

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: files only")


def _tree(root, commit="0123456789abcdef0123456789abcdef01234567", packed=False):
    (root / "forms").mkdir(parents=True)
    (root / "forms" / "a.py").write_text("x = 1\n")
    (root / "engine").mkdir()
    (root / "engine" / "b.py").write_text("y = 2\n")
    (root / "notes.txt").write_text("not code\n")
    git = root / ".git"
    git.mkdir()
    (git / "HEAD").write_text("ref: refs/heads/main\n")
    if packed:
        (git / "packed-refs").write_text(f"# pack-refs with: peeled\n{commit} refs/heads/main\n")
    else:
        (git / "refs" / "heads").mkdir(parents=True)
        (git / "refs" / "heads" / "main").write_text(commit + "\n")


@pytest.mark.parametrize("packed", [False, True])
def test_the_commit_and_the_source_hash(tmp_path, packed):
    _tree(tmp_path, packed=packed)
    first = source_identity(tmp_path)
    assert first["porous-pf"] == "0123456789abcdef0123456789abcdef01234567"
    assert len(first["source_sha256"]) == 16
    (tmp_path / "notes.txt").write_text("edited, not code\n")
    assert source_identity(tmp_path) == first
    (tmp_path / "forms" / "a.py").write_text("x = 3\n")           # an edited tree, same commit
    edited = source_identity(tmp_path)
    assert edited["porous-pf"] == first["porous-pf"] and edited["source_sha256"] != first["source_sha256"]
    (tmp_path / "forms" / "a.py").rename(tmp_path / "forms" / "c.py")   # same bytes, another file
    assert source_identity(tmp_path)["source_sha256"] != edited["source_sha256"]


def test_outside_a_clone_the_commit_is_unknown(tmp_path):
    (tmp_path / "forms").mkdir()
    assert source_identity(tmp_path)["porous-pf"] == "unknown"


def test_a_run_records_this_tree():
    v = versions()
    assert v["porous-pf"] != "" and len(v["source_sha256"]) == 16
    assert v["source_sha256"] == source_identity()["source_sha256"]
