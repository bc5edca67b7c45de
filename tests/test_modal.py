"""Modal analysis and frequency response (`jaxhex.modes`, `jaxhex.frf`) against SciPy's
eigensolvers, the modal expansion of the receptance, and the time-domain response of
`simulate` and `simulate_linear` to harmonic inputs."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxhex


@pytest.fixture(scope="module")
def system(prototype):
    s = jaxhex.assemble_linear(prototype)
    return tuple(np.asarray(a) for a in (s.M, s.D, s.K))


@pytest.fixture(scope="module")
def proto_modes(prototype):
    return jaxhex.modes(prototype)


def _scipy_eigenvalues(m, d, k):
    """Eigenvalues of `λ² M + λ D + K` by SciPy's generalised QZ solver (ggev) on the
    symmetric first-order pencil, sorted oscillatory ones (Im > 0) by |λ|. The
    coordinates are first scaled by 1/sqrt(M_ii) (the raw pencil mixes m, rad and
    √kg·m, and QZ then loses ~1e-9 of the eigenvalues); the eigenvectors are scaled back."""
    n = m.shape[0]
    scale = 1.0 / np.sqrt(np.diag(m))
    m, d, k = (scale[:, None] * a * scale[None, :] for a in (m, d, k))
    zero = np.zeros((n, n))
    a = np.block([[-k, zero], [zero, m]])
    b = np.block([[d, m], [m, zero]])
    lam, vec = scipy.linalg.eig(a, b)
    keep = lam.imag > 0
    order = np.argsort(np.abs(lam[keep]))
    return lam[keep][order], scale[:, None] * vec[:n, keep][:, order]


def test_modes_match_scipy(proto_modes, system):
    m, d, k = system
    lam, vec = _scipy_eigenvalues(m, d, k)
    md = proto_modes
    assert len(md.frequency) == m.shape[0] and len(md.overdamped) == 0
    f_ref = np.abs(lam) / (2 * np.pi)
    zeta_ref = -lam.real / np.abs(lam)
    err_f = np.max(np.abs(np.asarray(md.frequency) - f_ref) / f_ref)
    err_z = np.max(np.abs(np.asarray(md.damping_ratio) - zeta_ref))
    phi = np.asarray(md.shape)
    # Mode shapes: the same complex direction as SciPy's (MAC = 1), M-normalised, and
    # solutions of the quadratic eigenproblem.
    mac = np.abs(np.sum(phi.conj() * vec, 0)) ** 2 / (
        np.sum(np.abs(phi) ** 2, 0) * np.sum(np.abs(vec) ** 2, 0)
    )
    norm = np.real(np.einsum("ir,ij,jr->r", phi.conj(), m, phi))
    lam_j = np.asarray(md.eigenvalue)
    resid = [
        np.linalg.norm((lj**2 * m + lj * d + k) @ phi[:, j])
        / (np.linalg.norm(k @ phi[:, j]) + abs(lj) ** 2 * np.linalg.norm(m @ phi[:, j]))
        for j, lj in enumerate(lam_j)
    ]

    # Backward error of each eigenvalue alone: the smallest singular value of the
    # diagonally scaled λ² M + λ D + K (0 for an exact eigenvalue).
    def sigma_min(lj):
        q = lj**2 * m + lj * d + k
        sc = np.sqrt(np.diag(k) + abs(lj) ** 2 * np.diag(m))
        return np.linalg.svd(q / sc[:, None] / sc[None, :], compute_uv=False)[-1]

    back = max(sigma_min(lj) for lj in lam_j)
    back_ref = max(sigma_min(lj) for lj in lam)
    print(
        f"\nmodes vs scipy ggev: max rel err f_n {err_f:.2e}, max |Δζ| {err_z:.2e}, "
        f"min MAC {mac.min():.12f}, max residual {max(resid):.2e}, backward error "
        f"{back:.1e} (scipy's {back_ref:.1e}); "
        f"f_1…f_6 = {np.round(np.asarray(md.frequency[:6]), 3).tolist()} Hz"
    )
    # SciPy's QZ on the first-order pencil is the less accurate of the two here (its
    # backward error is printed): the comparison holds to its accuracy, ours to rounding.
    assert err_f < 1e-8
    assert err_z < 1e-8
    assert mac.min() > 1 - 1e-5
    assert back < 1e-13
    np.testing.assert_allclose(norm, 1.0, rtol=1e-10)
    assert max(resid) < 1e-10
    np.testing.assert_allclose(np.asarray(md.damped_frequency), lam.imag / (2 * np.pi), rtol=1e-8)
    share = np.asarray(md.platform_share)
    assert np.all((share >= -1e-12) & (share <= 1 + 1e-12))
    np.testing.assert_allclose(np.asarray(md.energy).sum(0)[:6] > 0, True)


def test_undamped_modes_are_the_generalised_symmetric_ones(prototype):
    """With every damper removed, f_n are sqrt(eig(K, M))/2π (SciPy eigh) and ζ = 0."""
    model = eqx.tree_at(
        lambda m: (m.rods.hinge_damping, m.rods.drive_damping, m.rods.modal_damping),
        prototype,
        (
            jnp.zeros(6),
            jnp.zeros(6),
            jnp.zeros_like(prototype.rods.modal_damping),
        ),
    )
    s = jaxhex.assemble_linear(model)
    w2 = scipy.linalg.eigh(np.asarray(s.K), np.asarray(s.M), eigvals_only=True)
    md = jaxhex.modes(model)
    f_ref = np.sqrt(w2) / (2 * np.pi)
    np.testing.assert_allclose(np.asarray(md.frequency), f_ref, rtol=1e-9)
    assert np.max(np.abs(np.asarray(md.damping_ratio))) < 1e-9


def test_receptance_is_the_modal_expansion(prototype, proto_modes, system):
    """H(ω) = (K − ω² M + jω D)⁻¹ equals Σ_r φ_r φ_rᵀ / (a_r (jω − λ_r)) + c.c. terms,
    a_r = φ_rᵀ (2 λ_r M + D) φ_r, built from the mode shapes alone."""
    m, d, _ = system
    freqs = np.array([5.0, 20.44, 33.0, 87.6, 365.0, 1500.0])
    h = np.asarray(jaxhex.frf(prototype, freqs, outputs="all", inputs="force").response)
    phi, lam = np.asarray(proto_modes.shape), np.asarray(proto_modes.eigenvalue)
    a = np.array([phi[:, r] @ (2 * lam[r] * m + d) @ phi[:, r] for r in range(lam.size)])
    jw = 2j * np.pi * freqs
    modal = np.einsum(
        "ir,jr,fr->fij", phi, phi, 1.0 / (a[None, :] * (jw[:, None] - lam[None, :]))
    ) + np.einsum(
        "ir,jr,fr->fij",
        phi.conj(),
        phi.conj(),
        1.0 / (a.conj()[None, :] * (jw[:, None] - lam.conj()[None, :])),
    )
    h6 = h[:, :, :6]
    ref = modal[:, :, :6]
    err = np.max(np.abs(h6 - ref)) / np.max(np.abs(h6))
    print(f"\nreceptance vs modal expansion: max |ΔH|/max|H| = {err:.2e}")
    assert err < 1e-9
    # Reciprocity (M, D, K symmetric): H is symmetric.
    hp = h[:, :6, :6]
    assert np.max(np.abs(hp - np.swapaxes(hp, 1, 2))) < 1e-10 * np.max(np.abs(hp))


def _steady_state(resp, amplitude, omega, ts):
    """`Re(H a e^{jωt})` for the input `A sin(ωt) = Re(−jA e^{jωt})`."""
    a = -1j * amplitude
    return np.real(np.asarray(resp)[None, :] * a * np.exp(1j * omega * np.asarray(ts))[:, None])


@pytest.mark.parametrize("f_hz, rod", [(30.0, 2), (370.0, 5)])
def test_steady_harmonic_drive_response_is_stationary_in_simulate(prototype, f_hz, rod):
    """Start `simulate` (the ODE, not the linear matrices) on the steady state that `frf`
    predicts for `d_rod = A sin(ωt)`: the motion must stay that harmonic (any error in
    H would start a transient)."""
    amp, omega = 1e-5, 2 * np.pi * f_hz
    r = jaxhex.frf(prototype, [f_hz], inputs="drive", outputs="all")
    h = np.asarray(r.response[0, :, rod - 1])
    z0 = np.real(-1j * amp * h)
    v0 = np.real(-1j * amp * 1j * omega * h)
    n = prototype.n_modes
    y0 = jaxhex.State(
        jaxhex.PlatformState(
            jnp.asarray(z0[:3]), jnp.asarray(v0[:3]), jnp.asarray(z0[3:6]), jnp.asarray(v0[3:6])
        ),
        jaxhex.RodState(
            jnp.asarray(z0[6:12]),
            jnp.asarray(v0[6:12]),
            jnp.asarray(z0[12:].reshape(6, n)),
            jnp.asarray(v0[12:].reshape(6, n)),
        ),
    )
    mask = np.zeros(6)
    mask[rod - 1] = amp
    excitation = jaxhex.Excitation(drive=jaxhex.Harmonic(mask, omega))
    ts = jnp.linspace(0.0, 0.05, 201)
    traj = jaxhex.simulate(prototype, excitation, ts, y0=y0, rtol=1e-11, atol=1e-16)
    ref = _steady_state(h[:6], amp, omega, ts)
    got = np.asarray(traj.X)
    err = np.max(np.abs(got - ref), axis=0) / np.max(np.abs(ref), axis=0)
    print(
        f"\n{f_hz} Hz drive on rod {rod}: max |ΔX|/max|X| per channel "
        f"{np.array2string(err, precision=1)}"
    )
    assert np.max(err) < 1e-9


def _fit_harmonic(ts, y, omega):
    basis = np.column_stack([np.sin(omega * ts), np.cos(omega * ts)])
    (s, c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return np.hypot(s, c), np.arctan2(c, s)  # y ≈ amp sin(ωt + phase)


@pytest.mark.parametrize("inputs", ["drive", "base"])
def test_frf_is_the_late_response_from_rest(prototype, inputs):
    """From rest, `simulate_linear` under `A sin(ωt)` on rod 3's drive (or base) for 8 s:
    after the transients have decayed (slowest mode: ζω = 3.2/s), the amplitude and
    phase of every platform channel over the last second are |H|·A and arg H."""
    f_hz, amp, rod = 55.0, 1e-6, 3
    omega = 2 * np.pi * f_hz
    mask = np.zeros(6)
    mask[rod - 1] = amp
    signal = jaxhex.Harmonic(mask, omega)
    excitation = (
        jaxhex.Excitation(drive=signal) if inputs == "drive" else jaxhex.Excitation(base=signal)
    )
    ts = jnp.linspace(0.0, 8.0, 16001)
    traj = jaxhex.simulate_linear(prototype, excitation, ts)
    late = np.asarray(ts) >= 7.0
    h = np.asarray(jaxhex.frf(prototype, [f_hz], inputs=inputs).response[0, :, rod - 1])
    errs = []
    for ch in range(6):
        a_fit, p_fit = _fit_harmonic(np.asarray(ts)[late], np.asarray(traj.X)[late, ch], omega)
        errs.append(
            (
                abs(a_fit / (abs(h[ch]) * amp) - 1),
                abs(np.angle(np.exp(1j * (p_fit - np.angle(h[ch]))))),
            )
        )
    errs = np.array(errs)
    print(
        f"\n{inputs} {f_hz} Hz on rod {rod}: max rel amplitude error {errs[:, 0].max():.1e}, "
        f"max phase error {errs[:, 1].max():.1e} rad"
    )
    assert errs[:, 0].max() < 1e-8
    assert errs[:, 1].max() < 1e-8


def test_frf_units_labels_and_errors(prototype):
    r = jaxhex.frf(prototype, [10.0], outputs=("x", "psi", "u1", "q1_1"), inputs=("x", "phi"))
    assert r.response.shape == (1, 4, 2)
    assert [r.unit(0, 0), r.unit(1, 1), r.unit(2, 0), r.unit(3, 0)] == [
        "m/N",
        "rad/N·m",
        "m/N",
        "√kg·m/N",
    ]
    d = jaxhex.frf(prototype, [10.0], inputs="drive")
    assert d.inputs == ("d1", "d2", "d3", "d4", "d5", "d6") and d.unit(0, 0) == "1"
    with pytest.raises(ValueError, match="unknown output"):
        jaxhex.frf(prototype, [10.0], outputs=("w",))
    with pytest.raises(ValueError, match="inputs must be"):
        jaxhex.frf(prototype, [10.0], inputs="torque")
    printed = prototype.with_options(variant="printed")
    with pytest.raises(ValueError, match="second-order"):
        jaxhex.modes(printed)
    with pytest.raises(ValueError, match="second-order"):
        jaxhex.frf(printed, [10.0], inputs="drive")
    sc = prototype.with_options(variant="static_correction")
    assert len(jaxhex.coordinate_labels(sc)) == 12 + 6 * (prototype.n_modes + 2)


def test_summary_names_units(proto_modes):
    text = proto_modes.summary(8)
    assert "f_n (Hz)" in text and "zeta (%)" in text
    assert len(text.splitlines()) == 9
