"""The assessment of a fit: the reasons given for strongly correlated pairs and the
warnings for parameters the record does not determine."""

import jax.numpy as jnp
import numpy as np

from jaxhex._identification._assessment import pair_reason, warnings_for
from jaxhex._identification._least_squares import uncertainty


def test_pair_reasons_name_the_pair():
    assert "series" in pair_reason("C", "c_h")
    assert "series" in pair_reason("C_m@1", "c_h@1")
    assert "breakpoint" in pair_reason("C_m", "A_1")
    assert "ramp" in pair_reason("A_1", "A_2")
    assert "series" not in pair_reason("C_m", "A_1")
    assert "total" in pair_reason("xi", "h_h")
    assert "offset" in pair_reason("offset:s1", "C")
    assert "combination" in pair_reason("m_j", "xi")


def test_kinematic_bias_is_the_gauss_newton_shift_in_standard_errors():
    """A residual difference `J δ` shifts a linear least-squares fit by exactly `δ`; its
    standard errors are `√diag((JᵀJ)⁻¹)` (unit noise). Anything else in the difference
    that `J` cannot express shifts nothing."""
    import numpy as np

    from jaxhex._identification._assessment import kinematic_bias

    rng = np.random.default_rng(3)
    jac = rng.normal(size=(200, 3)) * np.array([1.0, 30.0, 0.01])  # badly scaled columns
    delta = np.array([0.02, -0.001, 5.0])
    se = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    q, _ = np.linalg.qr(jac, mode="complete")
    orthogonal = q[:, 3:] @ rng.normal(size=197)  # invisible to the fit
    r_small = rng.normal(size=200)
    got = kinematic_bias(jac, r_small + jac @ delta + orthogonal, r_small)
    assert abs(got - np.max(np.abs(delta) / se)) <= 1e-9 * got
    assert kinematic_bias(jac, r_small + orthogonal, r_small) < 1e-9
    assert kinematic_bias(jac, r_small * np.nan, r_small) == float("inf")


def test_the_start_threshold_of_the_small_angle_test_is_never_below_the_estimates():
    """The start's test may be laxer than the estimate's, never stricter: a stricter
    one would refuse the exact path where the estimate's would accept it."""
    import pytest

    import jaxhex

    assert jaxhex.FitOptions().kinematic_bias_start >= jaxhex.FitOptions().kinematic_bias
    jaxhex.FitOptions(kinematic_bias=0.0, kinematic_bias_start=0.0)
    with pytest.raises(ValueError, match="kinematic_bias_start must be >= kinematic_bias"):
        jaxhex.FitOptions(kinematic_bias=0.5, kinematic_bias_start=0.2)
    with pytest.raises(ValueError, match="kinematic_bias must be >= 0"):
        jaxhex.FitOptions(kinematic_bias=-1.0)


def test_a_null_direction_is_named_with_its_partners():
    """Parameters with an infinite error (a direction of the Jacobian the record does not
    determine) are named in the warnings together with their partners."""
    rng = np.random.default_rng(3)
    base = rng.standard_normal((40, 2))
    jac = np.column_stack([base[:, 0], base[:, 1], 2.0 * base[:, 1]])  # only z2 + 2 z3 acts
    unc = uncertainty(jac, rng.standard_normal(40), jnp.asarray([0.1, 0.2, 0.3]), jnp.exp, 40)
    warns = warnings_for(("C_m", "C_a", "A_2"), unc, True, (0.5, 1.5), 1.0)
    assert any(w.startswith("C_a: not determined") and "A_2" in w for w in warns), warns
    assert any(w.startswith("A_2: not determined") and "C_a" in w for w in warns), warns
    assert not any(w.startswith("C_m") for w in warns), warns
