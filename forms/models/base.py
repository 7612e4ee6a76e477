"""What a model is: its unknowns, its forms and everything else that is model-specific.

A model is plain data plus functions; the engine and the commands ask it, and nothing outside
forms/models/ branches on a model's name."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import ufl


def schur_on_potential(fraction: str, potential: str) -> dict:
    """PETSc options of solver.linear = "fieldsplit" for a Cahn-Hilliard pair (fraction, potential):
    GMRES on a full Schur factorisation that eliminates the fraction. Its block is the lumped
    mass times the TS shift (diagonal), so "selfp" builds the exact Schur complement
    S = M_L + A_mu,c diag(A_c,c)^-1 A_c,mu (a biharmonic-like operator), solved by BoomerAMG."""
    return {"pc_fieldsplit_type": "schur", "pc_fieldsplit_schur_fact_type": "full",
            "pc_fieldsplit_schur_precondition": "selfp",
            f"fieldsplit_{fraction}_ksp_type": "preonly", f"fieldsplit_{fraction}_pc_type": "jacobi",
            f"fieldsplit_{potential}_ksp_type": "preonly", f"fieldsplit_{potential}_pc_type": "hypre",
            f"fieldsplit_{potential}_pc_hypre_type": "boomeramg"}


@dataclass(frozen=True)
class Forms:
    """What a model hands to the solver: UFL forms and expressions, nothing else."""

    residual: ufl.Form                      # F(u, u_t; v) = 0
    energy: ufl.Form                        # E = integral of f dx
    totals: Mapping[str, ufl.Form]          # conserved integrals, e.g. gas
    outputs: Mapping[str, ufl.core.expr.Expr]   # fields written to fields.xdmf
    positive: Mapping[str, ufl.core.expr.Expr]  # quantities that must stay > 0


@dataclass(frozen=True)
class Model:
    """A scene's model.

    fields: unknowns in order; algebraic: those without a time derivative (kept out of the
    time-error norm); build(u, u_t, v, p, terms[, potentials]) -> Forms;
    initial(parameters, initial_table, eta) -> {field: number or callable(x)} with x the
    (3, n) coordinates and eta the scene's seeded perturbation (callable(x));
    metrics(snapshot, scene) -> dict (analysis.snapshot.Snapshot of the output fields);
    dims: mesh dimensions the model's kinematics supports."""

    name: str
    fields: Sequence[str]
    algebraic: Sequence[str]
    terms: Sequence[str]
    parameters: Sequence[str]
    build: Callable[..., Forms] = field(repr=False)
    initial: Callable[..., Mapping] = field(repr=False)
    metrics: Callable[..., dict] = field(repr=False)
    dims: Sequence[int] = (1,)
    periodic_only: bool = False
    potentials: Sequence[str] = ("derived",)   # variants of the potentials this model offers
    splits: Mapping[str, Sequence[str]] | None = None   # named blocks for PCFIELDSPLIT
    bounds: Mapping[str, tuple] = field(default_factory=dict)   # admissible range of a field, e.g. d in [0, 1]
    columns: Sequence[str] = ()                # metrics shown in sweep tables
    compared_fields: Sequence[str] = ()        # fields the work-precision bench compares in L2
    compared_metrics: Sequence[tuple] = ()     # (metric, "count" | "relative" | "absolute")
    ensemble_figure: str | None = None         # plot of several runs of this model (solver.plot)
    analyses: Sequence[str] = ()               # commands that apply to this model, e.g. "lsa"
    fieldsplit_options: Mapping = field(default_factory=dict)   # PETSc options of solver.linear = "fieldsplit"
    algebraic_mumps: Mapping = field(default_factory=dict)      # MUMPS controls of the algebraic re-solve
    # field -> (shape, degree offset): e.g. {"u_s": ("vector", 1)} is a vector field one degree
    # above the scene's mesh.degree (Taylor-Hood against the pressure-like potential); others scalar
    elements: Mapping[str, tuple] = field(default_factory=dict)
    # What a scene may choose per face in its [boundary] table: role -> kind -> conditions, a
    # condition being ("fix", field, component) (homogeneous Dirichlet) or ("tie", field, component)
    # (the field equal along the face: one unknown, e.g. a rigid plate), component None (all),
    # "normal" (the face's normal component) or an index; kinds without conditions are natural
    # or the model's own boundary terms (build() gets boundary=, the resolved table)
    boundary_kinds: Mapping[str, Mapping[str, tuple]] = field(default_factory=dict)
    # role -> kind on each face the scene does not set: {"left": {...}, ..., "*": {...} (the rest)}
    boundary_defaults: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    # numbers a face table may carry besides its kinds: key -> (default, (check, allowed), meaning)
    boundary_values: Mapping[str, tuple] = field(default_factory=dict)
    # what is wrong with a resolved [boundary] table (faces, mesh dim, periodic flags, parameters), or None
    boundary_check: Callable[..., str | None] | None = field(default=None, repr=False)
    boundary: bool = False                     # build() takes ds=, the measure of the tagged faces
    # fields whose constant is free on a box periodic in every direction (a uniform translation,
    # a constant pressure): held at one node (solver.frame = "pin", the node nearest
    # solver.pin_at or the centre) or their means held by multipliers (solver.frame = "mean")
    pinned: Sequence[str] = ()
    # a fresh run starts from the undrained equilibrium of its initial state (its forms scale
    # every flux relative to the solid by p["drained"]; Problem.solve_undrained)
    undrained_start: bool = False
    safe_step: bool = False                    # Newton steps shortened to keep the positive quantities > 0
    consistent_degree: int = 1                 # lowest mesh.degree with a consistent discretisation (lower: a warning)

    def forms(self, u, u_t, v, p, terms=None, potentials="derived", ds=None, boundary=None) -> Forms:
        if potentials not in self.potentials:
            raise ValueError(f"model {self.name} offers potentials {self.potentials}, not {potentials!r}")
        kw = {"potentials": potentials} if len(self.potentials) > 1 else {}
        if self.boundary:
            kw["ds"] = ds
        if self.boundary_kinds:
            kw["boundary"] = boundary
        return self.build(u, u_t, v, p, tuple(terms or self.terms), **kw)

    def conditions(self, boundary: Mapping):
        """(face, role, kind, condition) for every condition of a resolved [boundary] table."""
        for face, table in boundary.items():
            for role, kinds in self.boundary_kinds.items():
                for cond in kinds[table[role]]:
                    yield face, role, table[role], cond

    def held_means(self, frame: str, periodic_flags) -> list:
        """The fields whose means solver.frame = "mean" holds (by multipliers): the pinned ones on
        a box periodic in every direction; [] otherwise (a pin, or nothing to fix)."""
        return list(self.pinned) if frame == "mean" and self.pinned and all(periodic_flags) else []

    def components(self, name: str, dim: int) -> int:
        """Number of scalar components of a field on a dim-dimensional mesh."""
        return dim if self.elements.get(name, ("scalar",))[0] == "vector" else 1
