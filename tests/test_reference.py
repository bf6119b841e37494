"""References: analytic derivatives against central differences."""

import numpy as np
import pytest

from autopilot.guidance.reference import PAPER_REFERENCE, AlignedSineReference, ReferenceError, SineReference

REFERENCES = [PAPER_REFERENCE, AlignedSineReference(1.0, 0.3), AlignedSineReference(2.0, 0.7)]
PAIRS = (("y_d", "ydot_d"), ("ydot_d", "ydd_d"), ("psi_d", "psidot_d"), ("psidot_d", "psidd_d"))


@pytest.mark.parametrize("ref", REFERENCES)
def test_derivatives_match_finite_differences(ref):
    t = np.linspace(0.0, 10.0, 20001)
    h = t[1] - t[0]
    samples = [ref(x) for x in t]
    for name, d_name in PAIRS:
        f = np.array([getattr(s, name) for s in samples])
        d = np.array([getattr(s, d_name) for s in samples])
        # Central differences are O(h^2): h = 5e-4 gives errors below 1e-5 here.
        np.testing.assert_allclose(np.gradient(f, h)[1:-1], d[1:-1], atol=1e-5, err_msg=d_name)


def test_aligned_reference_points_along_its_path():
    ref = AlignedSineReference(1.0, 0.3, u=1.0)
    for t in np.linspace(0, 20, 41):
        s = ref(float(t))
        assert np.tan(s.psi_d) == pytest.approx(s.ydot_d / 1.0, abs=1e-12)


def test_singular_heading_amplitude_refused():
    with pytest.raises(ReferenceError, match="cos psi"):
        SineReference(a_psi=2.0)
