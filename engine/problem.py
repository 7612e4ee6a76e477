"""The discrete problem: mesh, mixed space of the scene's unknowns, periodic
constraints, compiled forms and the assembly callbacks PETSc calls.

Periodicity uses dolfinx_mpc (engine.mesh.periodic_relation): each sub-space of the mixed
space is constrained (the whole mixed space cannot be located geometrically); a non-periodic
scene gets an empty constraint so there is one assembly path. Slave rows carry a zero
residual and a unit diagonal; the slave values are restored by back-substitution
before every assembly and before any output.
"""
from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field

import basix.ufl
import dolfinx
import dolfinx.fem.petsc
import dolfinx_mpc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from engine import mesh as meshes
from engine.scene import SWITCHES, Scene
from forms.models import MODELS, Forms, Model

# How long (s) a process waits for a kernel another process is compiling into the shared JIT cache.
# FFCx's default, 10 s, is shorter than one cavity-2d/3d Jacobian takes to compile: the members of a
# study run side by side (--ranks-per-run) on a cold cache failed with a JIT TimeoutError.
JIT_TIMEOUT = 1800


def compile_form(f):
    """dolfinx.fem.form with JIT_TIMEOUT (the other JIT options as dolfinx resolves them)."""
    return dolfinx.fem.form(f, jit_options={"timeout": JIT_TIMEOUT})


def compile_expression(e, V):
    """dolfinx.fem.Expression of e at V's interpolation points, with JIT_TIMEOUT."""
    return dolfinx.fem.Expression(e, V.element.interpolation_points(), jit_options={"timeout": JIT_TIMEOUT})


class KeptFactor:
    """The LU of a Newton solver kept across its iterations and solves: the Jacobian is assembled
    every iteration and solved by GMRES preconditioned by the LU of P, a copy of the Jacobian
    taken when `want` is set (PETSc refactorises only when P has changed). Problem.solve_algebraic
    sets `want` after a solve that failed (and solves again) or needed more than `max_its` GMRES
    iterations per Newton iteration. Measured on the output re-solves of cavity-2d (README,
    "Outputs with a kept factorisation")."""

    max_its = 10

    def __init__(self, A: PETSc.Mat, counts: dict):
        self.P = A.duplicate(copy=True)
        self.want = True
        self.counts = counts                 # Problem.assemblies: "algebraic_factorisations"
        counts.setdefault("algebraic_factorisations", 0)

    def update(self, J: PETSc.Mat) -> None:
        if self.want:
            J.copy(self.P, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self.counts["algebraic_factorisations"] += 1
            self.want = False


@dataclass
class Problem:
    scene: Scene
    model: Model
    mesh: dolfinx.mesh.Mesh
    W: dolfinx.fem.FunctionSpace            # mixed space of the unknowns
    mpc: dolfinx_mpc.MultiPointConstraint
    u: dolfinx.fem.Function                 # state (on mpc.function_space)
    u_t: dolfinx.fem.Function               # its time derivative
    shift: dolfinx.fem.Constant             # a in dF/du + a dF/du_t
    time: dolfinx.fem.Constant              # t of the current TS callback
    constants: dict
    forms: Forms
    residual: dolfinx.fem.Form
    jacobian: dolfinx.fem.Form
    energy: dolfinx.fem.Form
    totals: dict
    sub_maps: list                          # per field: dofs of W owned+ghost
    bcs: list = field(default_factory=list)  # the model's Dirichlet conditions (on W)
    pins: list = field(default_factory=list)  # (Constant, dofs of W): the pinned fields' values (hold_pins)
    # solver.frame = "mean": (field, its multiplier's name, Constant: the field's mean, [forms of
    # the mean of each component]) per pinned field (hold_frames)
    frames: list = field(default_factory=list)
    outputs: dict = field(default_factory=dict)   # name -> (Function, Expression)
    positivity: dict = field(default_factory=dict)  # name -> (Function, Expression), must stay > 0
    assemblies: dict = field(default_factory=lambda: {"residual": 0, "jacobian": 0})
    newton: object = None                   # stepping.NewtonWitness of the current TS: where Newton failed
    _algebraic: tuple | None = None
    _undrained: tuple | None = None
    _kept_factor: KeptFactor | None = None    # the algebraic solver's (solve_algebraic)
    _keep: list = field(default_factory=list)     # compiled forms and PETSc objects of the solvers above

    @property
    def comm(self):
        return self.mesh.comm

    @property
    def V(self):
        return self.mpc.function_space

    @property
    def names(self) -> list:
        """Every sub-space of W in order: the model's fields, then the frame's multipliers."""
        return list(self.model.fields) + self.multipliers

    @property
    def multipliers(self) -> list:
        return [m for _, m, _, _ in self.frames]

    # -- vectors and state ---------------------------------------------------
    def create_vector(self) -> PETSc.Vec:
        im = self.V.dofmap.index_map
        return dolfinx.la.create_petsc_vector(im, self.V.dofmap.index_map_bs)

    def create_matrix(self) -> PETSc.Mat:
        return dolfinx_mpc.assemble_matrix(self.jacobian, self.mpc, bcs=self.bcs, diagval=1.0)

    def _dirichlet_rows(self, F: PETSc.Vec, x: PETSc.Vec) -> None:
        """Rows of Dirichlet dofs: F = x - 0 (the Jacobian has a unit diagonal there)."""
        if self.bcs:
            dolfinx.fem.petsc.set_bc(F, self.bcs, x, -1.0)

    def initialise(self) -> int:
        """The consistent start of a fresh run: the undrained equilibrium of the initial state if
        the model asks for it (Model.undrained_start), else its algebraic equations solved."""
        return self.solve_undrained() if self.model.undrained_start else self.solve_algebraic()

    def solve_algebraic(self) -> int:
        """Solve the algebraic equations (potentials, damage) for the algebraic fields, the
        evolving fields held at their current values: a consistent start for the DAE, and
        consistent algebraic fields at interpolated output times. Returns Newton iterations."""
        if self._algebraic is None:
            self._algebraic = self._make_algebraic_solver()
        snes, x = self._algebraic
        kept = self._kept_factor
        if kept is None:
            return self._solve(self._algebraic, "the algebraic equations")
        start = x.duplicate()
        self.get_state(start)
        try:
            its = self._solve(self._algebraic, "the algebraic equations")
        except RuntimeError:
            # the kept factorisation no longer serves (GMRES failed): a fresh one, from the same start
            self.set_state(start)
            kept.want = True
            its = self._solve(self._algebraic, "the algebraic equations")
        finally:
            start.destroy()
        if snes.getLinearSolveIterations() > kept.max_its * max(1, its):
            kept.want = True                 # slow: the next re-solve factorises afresh
        return its

    def solve_undrained(self) -> int:
        """The undrained equilibrium of the current state: every equation with the fluxes
        relative to the solid switched off (the constant p["drained"] = 0) and u_t = u - u_now,
        i.e. the instantaneous jump of the skeleton in which no fluid moves relative to it (the
        solid carries the gas, the mixture's volume is kept) to mechanical equilibrium, the
        pressure its multiplier. A state out of equilibrium cannot start otherwise (the
        equilibrium is algebraic in u_s: the first step would have to jump)."""
        if self._undrained is None:
            self._undrained = self._make_undrained_solver()
        drained = self.constants["drained"]
        drained.value = 0.0
        try:
            return self._solve(self._undrained, "the undrained equilibrium of the initial state")
        finally:
            drained.value = 1.0

    def _solve(self, solver, what: str) -> int:
        snes, x = solver
        self.get_state(x)
        self.u0.x.array[:] = self.u.x.array
        snes.solve(None, x)
        its, reason = snes.getIterationNumber(), snes.getConvergedReason()
        self.set_state(x)
        if reason < 0:
            raise RuntimeError(f"could not solve {what} (SNES reason {reason})")
        return its

    def _make_undrained_solver(self):
        if not hasattr(self, "u0"):
            self.u0 = dolfinx.fem.Function(self.V)
        R = ufl.replace(self.forms.residual, {self.u_t: self.u - self.u0})
        return self._newton(R, "undrained_")

    def _make_algebraic_solver(self):
        model, W = self.model, self.W
        v = ufl.TestFunction(W)
        dim = self.mesh.topology.dim
        # a frame's multiplier is solved for with its field and held with it
        solved = set(model.algebraic) | {m for f, m, _, _ in self.frames if f in model.algebraic}
        of = {m: f for f, m, _, _ in self.frames}
        comps, k = [], 0
        for f in self.names:      # components of v, those of the evolving fields set to 0
            n = model.components(of.get(f, f), dim)
            comps += [v[k + c] if f in solved else 0 for c in range(n)]
            k += n
        keep = ufl.as_vector(comps) if len(comps) > 1 else comps[0]
        if not hasattr(self, "u0"):
            self.u0 = dolfinx.fem.Function(self.V)
        us, u0s, vs = ufl.split(self.u), ufl.split(self.u0), ufl.split(v)
        hold = sum(ufl.inner(us[i] - u0s[i], vs[i]) * ufl.dx
                   for i, f in enumerate(self.names) if f not in solved)
        R = ufl.replace(self.forms.residual, {v: keep}) + hold
        return self._newton(R, "algebraic_", model.algebraic_mumps, keep=True)

    def _newton(self, R, prefix: str, mumps=None, keep: bool = False):
        """A Newton solver (MUMPS LU, tight tolerances) of the form R(u) = 0 on the constrained space;
        mumps: MUMPS controls of its factorisation, {"cntl_1": 0.0, "icntl_7": 5, ...}, set on this
        solver's factor only (the options database would carry them to every later solver).
        keep: GMRES preconditioned by an LU kept across iterations and solves (KeptFactor: the
        output re-solves, at states close to each other), refactorised when asked (kept.want)."""
        W = self.W
        Rf = compile_form(R)
        Jf = compile_form(ufl.derivative(R, self.u, ufl.TrialFunction(W)))
        F, A = self.create_vector(), dolfinx_mpc.assemble_matrix(Jf, self.mpc, bcs=self.bcs, diagval=1.0)
        kept = KeptFactor(A, self.assemblies) if keep else None

        def fun(snes, x, F):
            self.set_state(x)
            with F.localForm() as f:
                f.set(0.0)
            dolfinx_mpc.assemble_vector(Rf, self.mpc, b=F)
            F.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            self._dirichlet_rows(F, x)

        def jacf(snes, x, J, P):
            self.set_state(x)
            dolfinx_mpc.assemble_matrix(Jf, self.mpc, bcs=self.bcs, diagval=1.0, A=J)
            if kept:
                kept.update(J)

        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(fun, F)
        snes.setJacobian(jacf, A, kept.P if kept else A)
        snes.setTolerances(rtol=1e-12, atol=1e-11, max_it=50)
        if kept:
            snes.getKSP().setType("gmres")
            snes.getKSP().setTolerances(rtol=1e-10, atol=1e-14, max_it=kept.max_its * 4)
            self._kept_factor = kept
        else:
            snes.getKSP().setType("preonly")
        pc = snes.getKSP().getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        opts = PETSc.Options()
        if not opts.hasName(f"{prefix}mat_mumps_icntl_14"):   # working space, as in engine.stepping
            opts[f"{prefix}mat_mumps_icntl_14"] = 100
            # marked as read: it is read at the first factorisation, and a start that needs
            # none (a state already in equilibrium) would leave PETSc warning of an unused option
            opts.getInt(f"{prefix}mat_mumps_icntl_14")
        snes.setFromOptions()
        if mumps:
            snes.getKSP().setOperators(A, kept.P if kept else A)
            pc.setFactorSetUpSolverType()
            factor = pc.getFactorMatrix()
            setters = {"cntl": factor.setMumpsCntl, "icntl": factor.setMumpsIcntl}
            for key, value in mumps.items():
                kind, _, n = key.partition("_")
                if kind not in setters or not n.isdigit():
                    raise ValueError(f"MUMPS control {key!r}: expected cntl_<n> or icntl_<n>")
                setters[kind](int(n), value)
        self._keep.append((Rf, Jf, F, A, kept))
        return snes, self.create_vector()

    def n_owned(self):
        return self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs

    def set_state(self, x: PETSc.Vec, fn: dolfinx.fem.Function | None = None) -> None:
        """Copy the owned entries of x into fn (default u), update ghosts and slaves."""
        fn = self.u if fn is None else fn
        n = self.n_owned()
        fn.x.array[:n] = x.getArray(readonly=True)[:n]
        fn.x.scatter_forward()
        self.mpc.backsubstitution(fn)

    def assign_fields(self, values: dict) -> None:
        """Set the unknowns from {field: Function on W.sub(i).collapse()[0]}; fields not named keep 0."""
        uW = dolfinx.fem.Function(self.W)
        for i, name in enumerate(self.model.fields):
            if name in values:
                dofs = self.W.sub(i).collapse()[1]
                uW.x.array[dofs] = values[name].x.array
        n = self.n_owned()
        self.u.x.array[:n] = uW.x.array[:n]
        self.u.x.scatter_forward()
        self.mpc.backsubstitution(self.u)

    def hold_pins(self) -> None:
        """The pinned fields held at their current values (a restart whose solver.pin_at moved
        the pin continues without a jump there; at the pin it came from they are 0 anyway)."""
        n = self.n_owned()
        for c, dofs in self.pins:
            own = dofs[dofs < n]
            mine = (float(self.u.x.array[own[0]]), 1) if own.size else (0.0, 0)
            value, count = self.comm.allreduce(mine[0]), self.comm.allreduce(mine[1])
            c.value = value / max(count, 1)

    def hold_frames(self) -> None:
        """solver.frame = "mean": each pinned field's mean held at the state's (0 from t = 0; a
        restart from a state whose frame was a pin continues without a jump)."""
        for _, _, c, means in self.frames:
            values = np.array([self.scalar(m) for m in means])
            c.value = values.reshape(c.value.shape)

    def get_state(self, x: PETSc.Vec) -> None:
        n = self.n_owned()
        x.getArray()[:n] = self.u.x.array[:n]

    # -- PETSc TS callbacks ----------------------------------------------------
    def ifunction(self, ts, t, x, xdot, F):
        self.time.value = t
        self.set_state(x)
        self.set_state(xdot, self.u_t)
        with F.localForm() as f_local:
            f_local.set(0.0)
        dolfinx_mpc.assemble_vector(self.residual, self.mpc, b=F)
        F.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._dirichlet_rows(F, x)
        self.assemblies["residual"] += 1

    def ijacobian(self, ts, t, x, xdot, a, A, P):
        self.set_state(x)
        self.set_state(xdot, self.u_t)
        self.shift.value = a
        self.time.value = t
        dolfinx_mpc.assemble_matrix(self.jacobian, self.mpc, bcs=self.bcs, diagval=1.0, A=P)
        if A != P:
            A.assemble()
        self.assemblies["jacobian"] += 1
        return True

    # -- scalar quantities ---------------------------------------------------------
    def scalar(self, form: dolfinx.fem.Form) -> float:
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def free_energy(self) -> float:
        return self.scalar(self.energy)

    def conserved(self) -> dict:
        return {k: self.scalar(f) for k, f in self.totals.items()}

    def field_dofs(self, name: str) -> np.ndarray:
        return self.sub_maps[self.names.index(name)]

    def update_outputs(self) -> dict:
        for fn, expr in self.outputs.values():
            fn.interpolate(expr)
        return {k: fn for k, (fn, _) in self.outputs.items()}


def build(scene: Scene, comm=MPI.COMM_WORLD, mesh: dolfinx.mesh.Mesh | None = None,
          source=None) -> Problem:
    """Everything that is created once: spaces, constraints, compiled forms.

    source: optional callable (tests: manufactured solutions) returning a UFL form added to
    the residual, called as source(v, constants, time) with time the Constant the TS callbacks
    keep at the current time (and ds=, the tagged boundary measure, if it takes that keyword)."""
    model = MODELS[scene.model]
    mesh = meshes.create(scene.mesh, comm) if mesh is None else mesh
    if mesh.topology.dim not in model.dims:
        raise ValueError(f"model '{model.name}' is set in {' or '.join(f'{d}D' for d in model.dims)}, "
                         f"not on a {mesh.topology.dim}D mesh")
    degree = scene.mesh["degree"]
    # nodes at the Gauss-Lobatto points (equispaced for degree <= 2), where forms.gradient_flow.lumped integrates
    el = basix.ufl.element("Lagrange", mesh.basix_cell(), degree, basix.LagrangeVariant.gll_warped)
    elements = []
    for name in model.fields:
        shape, offset = model.elements.get(name, ("scalar", 0))
        elements.append(basix.ufl.element("Lagrange", mesh.basix_cell(), degree + offset,
                                          basix.LagrangeVariant.gll_warped,
                                          shape=(mesh.geometry.dim,) if shape == "vector" else None))
    flags = meshes.periodic(scene.mesh)
    means = model.held_means(scene.solver.get("frame", "pin"), flags)
    vector = {name: model.elements.get(name, ("scalar",))[0] == "vector" for name in means}
    for name in means:       # the multipliers of the means: one number per component (tied below)
        elements.append(basix.ufl.element("Lagrange", mesh.basix_cell(), 0, discontinuous=True,
                                          shape=(mesh.geometry.dim,) if vector[name] else None))
    W = dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element(elements))
    tags = meshes.facet_tags(mesh) if (scene.boundary or model.boundary) else None
    pins = [] if means else pinned_conditions(model, W, flags, scene.solver.get("pin_at") or None)
    bcs = dirichlet_conditions(model, W, tags, scene.boundary) + [bc for bc, _, _ in pins]

    mpc = dolfinx_mpc.MultiPointConstraint(W)
    relation = meshes.periodic_relation(mesh, flags)
    if relation is not None:
        for i, name in enumerate(model.fields):
            n = model.components(name, mesh.topology.dim)
            for sub in ([W.sub(i)] if n == 1 else [W.sub(i).sub(c) for c in range(n)]):
                mpc.create_periodic_constraint_geometrical(sub, *relation, bcs)
    for face, role, kind, (what, name, comp) in model.conditions(scene.boundary):
        if what == "tie":
            tie_constraint(mpc, _subspace(model, W, name, comp, face), tags.find(meshes.TAGS[face]))
    nf = len(model.fields)
    for k, name in enumerate(means):
        sub = W.sub(nf + k)
        n = model.components(name, mesh.geometry.dim)      # a vector in 1D: one component, no sub-spaces
        for s in [sub] if n == 1 else [sub.sub(c) for c in range(n)]:
            tie_dofs(mpc, s, np.asarray(s.collapse()[1], dtype=np.int32))
    mpc.finalize()
    V = mpc.function_space

    u = dolfinx.fem.Function(V, name="state")
    u_t = dolfinx.fem.Function(V, name="state_t")
    shift = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
    constants = {k: float(v) if k in SWITCHES else dolfinx.fem.Constant(mesh, PETSc.ScalarType(v))
                 for k, v in scene.parameters.items()}

    time = dolfinx.fem.Constant(mesh, PETSc.ScalarType(scene.time["t0"]))
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags) if tags is not None else None
    # engine-provided: the time, and the switch of the fluxes relative to the solid (1; 0 in
    # the undrained start, Problem.solve_undrained)
    provided = {"t": time, "drained": dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))}
    us, vs = ufl.split(u), ufl.TestFunctions(W)
    forms = model.forms(us[:nf], ufl.split(u_t)[:nf], vs[:nf], {**constants, **provided},
                        terms=scene.energy_terms, potentials=scene.potentials, ds=ds,
                        boundary=scene.boundary)
    frames = []
    volume = float(np.prod([b - a for a, b in meshes.bounding_box(mesh)]))   # the periodic box's
    for k, name in enumerate(means):
        i, n = model.fields.index(name), mesh.geometry.dim
        c = dolfinx.fem.Constant(mesh, np.zeros(n, dtype=PETSc.ScalarType) if vector[name] else PETSc.ScalarType(0))
        forms = dataclasses.replace(forms, residual=forms.residual + frame_terms(us[i], vs[i], us[nf + k], vs[nf + k], c))
        frames.append((name, f"lambda_{name}", c,
                       [compile_form(us[i][j] / volume * ufl.dx) for j in range(n)] if vector[name] else
                       [compile_form(us[i] / volume * ufl.dx)]))
    if source is not None:
        extra = {"ds": ds} if "ds" in inspect.signature(source).parameters else {}
        forms = dataclasses.replace(forms, residual=forms.residual + source(vs[:nf], constants, time, **extra))
    du = ufl.TrialFunction(W)
    jac = ufl.derivative(forms.residual, u, du) + shift * ufl.derivative(forms.residual, u_t, du)

    sub_maps = [W.sub(i).collapse()[1] for i in range(nf + len(means))]
    problem = Problem(
        scene=scene, model=model, mesh=mesh, W=W, mpc=mpc, u=u, u_t=u_t, shift=shift, time=time,
        constants={**constants, "drained": provided["drained"]}, forms=forms,
        residual=compile_form(forms.residual), jacobian=compile_form(jac),
        energy=compile_form(forms.energy),
        totals={k: compile_form(f) for k, f in forms.totals.items()},
        sub_maps=[np.asarray(m, dtype=np.int32) for m in sub_maps], bcs=bcs,
        pins=[(c, dofs) for _, c, dofs in pins], frames=frames)

    V1 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))    # outputs at the vertices (XDMF)
    for name, expr in forms.outputs.items():
        fn = dolfinx.fem.Function(V1, name=name)
        problem.outputs[name] = (fn, compile_expression(expr, V1))
    # bounds at every node of the unknowns (of the highest-degree element: where the nodal rule
    # evaluates), cell by cell: a discontinuous space, because a quantity of a gradient (det(I -
    # grad u_s)) differs between the cells that share a node, and a continuous interpolant keeps
    # one cell's value there (found: det < 0 at a node of one cell, hidden by its neighbour's
    # positive value, made the residual NaN after the checks passed)
    top = max(degree + model.elements.get(f, ("scalar", 0))[1] for f in model.fields)
    Vk = dolfinx.fem.functionspace(mesh, basix.ufl.element("Lagrange", mesh.basix_cell(), top,
                                                           basix.LagrangeVariant.gll_warped,
                                                           discontinuous=True))
    for name, expr in forms.positive.items():
        fn = dolfinx.fem.Function(Vk, name=name)
        problem.positivity[name] = (fn, compile_expression(expr, Vk))
    return problem


def _subspace(model: Model, W, name: str, comp, face: str):
    """The sub-space of W of a field's component: None (a scalar field), "normal" (the face's)
    or an index."""
    i = model.fields.index(name)
    if model.components(name, W.mesh.geometry.dim) == 1:
        return W.sub(i)
    return W.sub(i).sub(meshes.FACES[face][0] if comp == "normal" else comp)


def dirichlet_conditions(model: Model, W, tags, boundary: dict) -> list:
    """The homogeneous Dirichlet conditions ("fix") of the resolved [boundary] table on W."""
    fdim = W.mesh.topology.dim - 1
    bcs = []
    for face, role, kind, (what, name, comp) in model.conditions(boundary):
        if what != "fix":
            continue
        n = model.components(name, W.mesh.geometry.dim)
        subs = [_subspace(model, W, name, comp, face)] if comp is not None or n == 1 else \
            [W.sub(model.fields.index(name)).sub(c) for c in range(n)]
        for sub in subs:
            dofs = dolfinx.fem.locate_dofs_topological(sub, fdim, tags.find(meshes.TAGS[face]))
            bcs.append(dolfinx.fem.dirichletbc(PETSc.ScalarType(0), dofs, sub))
    return bcs


def pinned_conditions(model: Model, W, periodic_flags, pin_at=None) -> list:
    """[(bc, Constant, dofs)]: the model's pinned fields held (every component, each at the value of
    its Constant, 0 until Problem.hold_pins) at one node of their element, the one nearest pin_at
    (default the centre) of a box periodic in every direction, off its faces. Not on a periodic face:
    dolfinx_mpc adds a slave's row to its master's after the Dirichlet rows are set (measured:
    a pin at the lower corner, a periodic master, left its row polluted and Newton stalled);
    on a strip one cell wide only the element's interior nodes are off the faces."""
    if not model.pinned or not all(periodic_flags):
        return []
    mesh = W.mesh
    box = meshes.bounding_box(mesh)
    centre = np.array([(a + b) / 2 for a, b in box] if pin_at is None else [float(v) for v in pin_at])
    scale = max(b - a for a, b in box)
    bcs = []
    for name in model.pinned:
        i = model.fields.index(name)
        n = model.components(name, mesh.geometry.dim)
        for sub in [W.sub(i)] if n == 1 else [W.sub(i).sub(c) for c in range(n)]:
            V, _ = sub.collapse()
            x = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local, : centre.size]
            lo, hi = np.array([a for a, _ in box]), np.array([b for _, b in box])
            x = x[np.all((x - lo > 1e-10 * scale) & (hi - x > 1e-10 * scale), axis=1)]
            dist = np.linalg.norm(x - centre, axis=1)
            mine = (float(dist.min()), *x[np.argmin(dist)]) if dist.size else (np.inf,) * (1 + centre.size)
            point = np.array(min(mesh.comm.allgather(mine))[1:])

            def near(xx, point=point):
                return np.all(np.abs(xx[: point.size].T - point) < 1e-10 * scale, axis=1)
            dofs = dolfinx.fem.locate_dofs_geometrical((sub, V), near)[0]
            value = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0))
            bcs.append((dolfinx.fem.dirichletbc(value, dofs, sub), value, np.asarray(dofs)))
    return bcs


def frame_terms(w, v, lam, eta, mean):
    """The mean of a field w held at `mean` by a multiplier lam (one number per component: its
    dofs tied), v and eta their test functions: the Lagrangian's integral lam . (w - mean) dx.
    In the field's equation lam is a uniform load, the Lagrange multiplier of the constraint;
    where the discrete equations are exactly invariant under a constant added to w it is 0."""
    return (ufl.inner(lam, v) + ufl.inner(w - mean, eta)) * ufl.dx


def tie_constraint(mpc, sub, facets) -> None:
    """All dofs of the sub-space on the facets equal to one of them (the one of least global
    index, the master): a rigid plate's normal displacement, one unknown whose equation is the
    sum of the rows it replaces (the plate's force balance)."""
    W = mpc.V
    tie_dofs(mpc, sub, dolfinx.fem.locate_dofs_topological(sub, W.mesh.topology.dim - 1, facets))


def tie_dofs(mpc, sub, dofs) -> None:
    """The dofs (of W, local, a sub-space's) equal to the one of least global index (the master)."""
    W = mpc.V
    comm = W.mesh.comm
    im, bs = W.dofmap.index_map, W.dofmap.index_map_bs
    glob = im.local_to_global((dofs // bs).astype(np.int32)).astype(np.int64) * bs + dofs % bs
    owned = dofs < im.size_local * bs
    big = np.iinfo(np.int64).max
    master = comm.allreduce(int(glob[owned].min()) if owned.any() else big, op=MPI.MIN)
    if master == big:
        raise ValueError("nothing to tie: no degrees of freedom")
    owner = comm.allreduce(comm.rank if master in glob[owned] else comm.size, op=MPI.MIN)
    slaves = dofs[glob != master].astype(np.int32)
    n = slaves.size
    mpc.add_constraint(W, slaves, np.full(n, master, dtype=np.int64), np.ones(n, dtype=PETSc.ScalarType),
                       np.full(n, owner, dtype=np.int32), np.arange(n + 1, dtype=np.int32))
