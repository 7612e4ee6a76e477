"""Flow-driven compaction (paper Fig. FDD): steady states approach the sharp-interface
solution as Gamma2 decreases; solid conserved; the reference computed three ways."""
import numpy as np
import pytest

from analysis import sharp_interface as si
from conftest import run_cli, serial_only, summary

P = {"phi0": 0.5, "Q0": 0.2, "D": 2.0, "varsigma": 0.1, "Theta": 1e-4}


def test_reference_three_ways():
    q, c, s = si.quadrature(P), si.closed_form(P), si.shooting(P)
    assert abs(q.delta - c.delta) < 1e-12 and abs(q.phi_1 - c.phi_1) < 1e-12
    assert abs(q.delta - s.delta) < 1e-8 and abs(q.phi_1 - s.phi_1) < 1e-8
    x = np.linspace(max(q.delta, s.delta) + 1e-9, 1, 501)
    assert np.abs(q.profile(x) - s.profile(x)).max() < 1e-6
    # solid is conserved by the reference: integral of (1 - phi) = 1 - phi0
    xf = np.linspace(0, 1, 200001)
    assert abs(np.trapezoid(1 - q.profile(xf), xf) - (1 - P["phi0"])) < 1e-5


def test_printed_I2_weight_does_not_conserve_solid():
    """ERRATA item 2: with the printed weight (phi - phi0)/(1 - phi) the packing holds the wrong amount of solid."""
    phi0 = P["phi0"]
    I1 = si._I(P, lambda s: 1.0)
    ref = si._solve(P, I1, si._I(P, lambda s: (s - phi0) / (1 - phi0)), "corrected")
    bad = si._solve(P, I1, si._I(P, lambda s: (s - phi0) / (1 - s)), "printed")
    xf = np.linspace(0, 1, 200001)
    solid = [np.trapezoid(1 - r.profile(xf), xf) for r in (ref, bad)]
    assert abs(solid[0] - 0.5) < 1e-5 and abs(solid[1] - 0.5) > 1e-2


@serial_only
def test_rms_decreases_with_gamma2(tmp_path):
    rms = []
    for g, cells in ((1e-3, 1000), (1e-4, 2000), (1e-5, 2000)):
        out = tmp_path / f"g{g}"
        run_cli("run", "compaction", "--set", f"Gamma2={g}", "--set", f"mesh.cells={cells}",
                "--quiet", "--output", str(out), ranks=2)
        s = summary(out)
        assert s["status"] == "completed" and "steady state" in s["reason"]
        assert abs(s["conserved"]["relative_drift"]["solid"]) < 1e-9
        m = s["metrics"][-1]
        rms.append(m["rms_sharp_interface"])
        ref = si.quadrature(P)
        assert abs(m["delta"] - ref.delta) < 0.01 and abs(m["phi_at_1"] - ref.phi_1) < 0.01
        assert s["parameters"]["Lambda_d"] == pytest.approx(0.1 * g)
    assert rms[0] > rms[1] > rms[2], rms
