"""The run's own exceptions (no PETSc or MPI here, so that readers can import them)."""


class RunFailure(RuntimeError):
    """A run that cannot go on; the message says what, where and when."""


class IOFailure(RunFailure):
    """A write (or another file operation) of the run failed; raised on every rank alike."""
