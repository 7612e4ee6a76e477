"""The TS Jacobian dF/du + a dF/du_t that Newton solves with is the derivative of the residual
it solves (a Taylor test): |F(u + e v, u_t + a e v) - F(u, u_t) - e J v| falls as e^2, in the
direction of each field separately, at a perturbed state off the base state (every term active:
gradients, the skeleton's stretch, the damage), through the same assembly as the run (the
periodic constraint, the frame's multipliers, the shift a).

Session 26 ran this on D = 2 seed 2's damaged state at t = 0.0118 (cells at J 66) to find why Newton
converges only linearly there: slopes 2.00-2.14 in every field, so the Jacobian is exact and the
slow Newton solves come from the residual's own nonlinearity (docs/cavity-notes.md, "Newton failures past
formation")."""
import numpy as np
import pytest
from mpi4py import MPI

from engine import bounds, scene
from engine import mesh as meshes
from engine.initial import initial_values, interpolate_fields, perturbation
from engine.problem import build

CASES = {
    "cavity-2d": ["mesh.cells=[6, 6]"],
    "cavity-2d-pin": ["mesh.cells=[6, 6]", "solver.frame=pin"],
    "cavity": ["mesh.cells=60"],
    "compaction-2d": ["mesh.cells=[6, 6]"],
    "gas-liquid-2d": ["mesh.cells=[8, 8]"],
}
EPS = (1e-3, 1e-4, 1e-5)


def _vector(pb, rng, dofs, scale):
    v = pb.create_vector()
    v.set(0.0)
    a = v.getArray()
    a[dofs] = scale * rng.standard_normal(dofs.size)
    slaves = np.asarray(pb.mpc.slaves, dtype=np.int64)
    a[slaves[slaves < pb.n_owned()]] = 0.0      # the periodic images are their masters' copies
    for bc in pb.bcs:                           # held dofs (Dirichlet, pins): the Newton update is 0
        idx, owned = bc.dof_indices()
        a[idx[:owned]] = 0.0
    return v


def _size(x, dofs, comm) -> float:
    """The largest |value| of a field over all ranks (1e-3 for a field that is zero)."""
    return comm.allreduce(float(np.abs(x.getArray()[dofs]).max(initial=0.0)), op=MPI.MAX) or 1e-3


@pytest.mark.parametrize("case", sorted(CASES))
def test_jacobian_is_the_derivative_of_the_residual(case):
    name = case.removesuffix("-pin")
    sc = scene.load(name, CASES[case])
    comm = MPI.COMM_WORLD
    pb = build(sc, comm)
    eta = perturbation(sc.initial, meshes.bounding_box(pb.mesh), comm, meshes.periodic(sc.mesh))
    interpolate_fields(pb, initial_values(sc, eta))
    pb.initialise()
    rng = np.random.default_rng(1 + comm.rank)
    n = pb.n_owned()
    x = pb.create_vector()
    pb.get_state(x)
    xd, dx = pb.create_vector(), pb.create_vector()
    for f in pb.names:                        # off the base state: each field moved by 2 % of its size
        dofs = pb.field_dofs(f)
        dofs = dofs[dofs < n]
        size = _size(x, dofs, comm)
        dx.axpy(1.0, _vector(pb, rng, dofs, 0.02 * size))
        xd.axpy(1.0, _vector(pb, rng, dofs, 0.1 * size))
    for _ in range(12):                       # halved until admissible (a thin box's displacement)
        pb.set_state(x + dx)
        if min((m for m, _ in bounds.minima(pb).values()), default=1.0) > 0:
            break
        dx.scale(0.5)
    else:
        pytest.fail(f"no admissible state near the initial one: {bounds.minima(pb)}")
    x.axpy(1.0, dx)
    pb.set_state(x)
    a = 1e3                                    # the shift of a step dt ~ 1e-3

    def residual(y, yd):
        F = pb.create_vector()
        pb.ifunction(None, 0.0, y, yd, F)
        return F

    F0 = residual(x, xd)
    A = pb.create_matrix()
    pb.ijacobian(None, 0.0, x, xd, a, A, A)
    for f in pb.names:
        dofs = pb.field_dofs(f)
        dofs = dofs[dofs < n]
        size = _size(x, dofs, comm)
        v = _vector(pb, rng, dofs, 1e-2 * size)
        Jv = pb.create_vector()
        A.mult(v, Jv)
        rem = []
        for e in EPS:
            y, yd = x.copy(), xd.copy()
            y.axpy(e, v)
            yd.axpy(a * e, v)
            r = residual(y, yd)
            r.axpy(-1.0, F0)
            r.axpy(-e, Jv)
            rem.append(r.norm())
        floor = 1e-13 * F0.norm() + 1e-16 * Jv.norm() / EPS[-1]  # the residual's round-off
        if comm.rank == 0:
            print(f"{case} {f}: |Jv| {Jv.norm():.3e} remainders {' '.join(f'{q:.2e}' for q in rem)}")
        if max(rem) < 100 * floor:
            continue                           # linear in this field: exact to round-off
        for r1, r2 in zip(rem, rem[1:]):
            if r2 < 100 * floor:
                break
            assert r1 / r2 > 10 ** 1.8, (case, f, rem)    # second order: a factor 100 per decade of e
        assert rem[0] < 0.1 * EPS[0] * Jv.norm(), (case, f, rem)   # and small against the first order
