"""The Fig. 10 design study (experiments/paper000_design.py): the layout family against
`six_six_layout`, the surrogates against exact answers and finite differences, and the
shipped robot `data/paper000.toml` against every criterion of Figs. 10 and 11."""

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from experiments import paper000_design as design

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "data" / "paper000.toml"


def _params(**kw):
    p = {q.name: q.start for q in design.PARAMETERS}
    p.update(kw)
    return jnp.array([p[n] for n in design.NAMES])


@pytest.mark.parametrize("stretch", [(1.0, 1.0, 37.0), (1.12, 0.9, 0.0), (0.9, 1.1, 90.0)])
def test_layout_family_is_six_six_layout(stretch):
    """A stretch along x, y (angle 0, or 90° with the factors swapped) is
    `six_six_layout`'s `base_stretch`; no stretch is the round layout at any angle."""
    s1, s2, angle = stretch
    g = design.geometry(_params(stretch_1=s1, stretch_2=s2, stretch_angle_deg=angle))
    sx, sy = (s2, s1) if angle == 90.0 else (s1, s2)
    ref = jaxhex.six_six_layout(
        0.25, 0.15, 0.40, np.deg2rad(20.0), np.deg2rad(20.0), base_stretch=(sx, sy)
    )
    for a, b in (
        (g.base_joints, ref.base_joints),
        (g.platform_joints, ref.platform_joints),
        (g.pole, ref.pole),
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-15)


def test_inertia_is_a_body_and_bounds_round_trip():
    p = _params(extent_x=0.05, extent_y=0.2, extent_z=0.1)
    inertia = np.asarray(design.inertia(p))
    w = np.sort(np.linalg.eigvalsh(inertia))
    assert w[0] > 0 and w[0] + w[1] >= w[2] - 1e-15  # triangle inequality
    np.testing.assert_allclose(
        np.diag(inertia), 15.0 * np.array([0.2**2 + 0.1**2, 0.05**2 + 0.1**2, 0.05**2 + 0.2**2])
    )
    back = design.to_physical(design.to_unconstrained(np.asarray(p)))
    np.testing.assert_allclose(np.asarray(back), np.asarray(p), rtol=1e-12)
    lo = np.array([q.lo for q in design.PARAMETERS])
    hi = np.array([q.hi for q in design.PARAMETERS])
    for z in (-40.0, 40.0):
        v = np.asarray(design.to_physical(jnp.full(len(design.NAMES), z)))
        tol = 1e-12 * np.maximum(np.abs(lo), np.abs(hi))
        assert np.all(v >= lo - tol) and np.all(v <= hi + tol)


def test_support_ellipse_is_exact_on_an_ellipse():
    """The p-norm extents of a uniformly parametrised ellipse are one constant times its
    support function, so the fit returns its ratio and orientation exactly."""
    t = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    tilt = np.deg2rad(23.0)
    rot = np.array([[np.cos(tilt), -np.sin(tilt)], [np.sin(tilt), np.cos(tilt)]])
    xy = (np.c_[1.6 * np.cos(t), np.sin(t)] @ rot.T) * 1e-7 + [2e-8, -1e-8]
    axis = jnp.array([np.cos(0.3), np.sin(0.3)])
    ratio, angle = design.support_ellipse(jnp.asarray(xy), axis)
    assert float(ratio) == pytest.approx(1.6, rel=1e-9)
    assert float(angle) == pytest.approx(tilt - 0.3, abs=1e-9)


@pytest.fixture(scope="module")
def short_case():
    proto = jaxhex.load_prototype()
    ts = jnp.linspace(0.0, 0.2, 501)
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=10e-6, duration=0.5e-3))
    return design.Case(proto, exc, ts, 20)


@pytest.mark.slow
def test_surrogate_gradient_matches_finite_differences(short_case):
    """d loss/dz through simulate_linear against central differences, every variable."""
    z = design.to_unconstrained(np.array([q.start for q in design.PARAMETERS]))
    aims = jnp.array([1.55, 0.65, 0.3])
    (value, _), grad = design._value_and_grad(z, short_case, aims)
    f = jax.jit(lambda zz: design.loss(zz, short_case, aims)[0])
    h = 1e-5
    fd = np.array(
        [(float(f(z.at[i].add(h))) - float(f(z.at[i].add(-h)))) / (2 * h) for i in range(z.size)]
    )
    g = np.asarray(grad)
    err = np.max(np.abs(g - fd)) / np.max(np.abs(fd))
    print(f"\nloss {float(value):.4f}: max |grad − FD| / max |FD| = {err:.2e}")
    assert err < 1e-5


def test_shipped_config_has_its_sources():
    text = SHIPPED.read_text(encoding="utf-8")
    assert "found by experiments/paper000_design.py" in text
    assert "prototype's value" in text
    model = jaxhex.load_config(SHIPPED)
    lengths = np.asarray(model.rod_lengths)
    assert np.all((lengths > design.ROD_LENGTH[0]) & (lengths < design.ROD_LENGTH[1]))
    b, p = np.asarray(model.geometry.base_joints), np.asarray(model.geometry.platform_joints)
    for joints in (b, p):  # the two hinges of each pair ≥ 40 mm apart (less the rounding)
        pairs = [np.linalg.norm(joints[i] - joints[j]) for i, j in ((0, 1), (2, 3), (4, 5))]
        assert min(pairs) >= design.MIN_CHORD - 1e-4, pairs


@pytest.mark.slow
def test_shipped_robot_meets_figs_10_and_11():
    """Every criterion, measured exactly on the file a user loads."""
    model = jaxhex.load_config(SHIPPED)
    ex = design.exact_measures(model, 6.0)
    holds = design.fig10_holds(ex)
    print(
        f"\nratio {ex['ratio']:.3f}, angle {ex['angle_deg']:.2f}°, velocity ratio "
        f"{ex['velocity_ratio']:.3f}, openness {ex['spiral']['median_openness']:.3f}, fades to "
        f"{ex['spiral']['final_over_peak']:.3f}"
    )
    assert holds["all"], holds
    spacing = float(SHIPPED.read_text().split(" ms apart")[0].split()[-1]) * 1e-3
    packet, _, _ = design.packet_measures(model, spacing, 6.0, ex["loop_hz"], ex["axes"])
    during, after = packet["packet_ratio"], packet["fading_ratio"]
    print(f"packet {spacing * 1e3:.1f} ms: {during:.3f} during, {after:.3f} after")
    assert packet["holds"], packet


@pytest.mark.slow
def test_design_quick(tmp_path):
    result = design.main(quick=True, out_dir=tmp_path)
    on_disk = json.loads((tmp_path / "paper000_design.json").read_text())
    assert on_disk["fig10"]["ratio"] == pytest.approx(result["fig10"]["ratio"])
    for name in ("paper000_design.png", "paper000_fig10.png", "paper000_fig11.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    model = jaxhex.load_config(tmp_path / "paper000.toml")  # the written robot loads
    assert math.isfinite(float(model.rods.stiffness.C[0]))
    assert len(on_disk["history"]) == on_disk["setup"]["steps"] * 2
