"""Fuzzy sweeps: containment, the vertex method's blind spot, influence, resume."""

import itertools
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
import jaxhex._sweeps._members as members_module
import jaxhex._sweeps._sweep as sweep_module
from jaxhex import FuzzyParameter
from jaxhex._solution._discrete import compact_plan, input_plan
from jaxhex._sweeps._sweep import _cut_points, _influence, member_count

TS = jnp.linspace(0.0, 0.04, 81)  # s
EXC = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
C_FUZZY = FuzzyParameter("C", 0.75e6, 1.0e6, 1.25e6)  # N/m, ±25 %
ALPHAS = (0.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def sweeps(prototype):
    vertex = jaxhex.fuzzy_sweep(
        prototype, EXC, TS, [C_FUZZY], ALPHAS, method="vertex", chunk=8, progress=False
    )
    general = jaxhex.fuzzy_sweep(prototype, EXC, TS, [C_FUZZY], ALPHAS, chunk=8, progress=False)
    rng = np.random.default_rng(7)
    samples = {}
    for a in (0.0, 0.5):
        lo, hi = (float(v) for v in C_FUZZY.alpha_cut(a))
        mc = rng.uniform(lo, hi, size=(64, 1))
        samples[a] = jaxhex.evaluate_members(
            prototype, EXC, TS, [C_FUZZY], mc, chunk=64, progress=False
        )[0]
    return vertex, general, samples


def test_envelopes_nested_and_peak_level_is_crisp(prototype, sweeps):
    _, general, _ = sweeps
    assert np.all(general.lower[0] <= general.lower[1] + 1e-20)
    assert np.all(general.upper[1] <= general.upper[0] + 1e-20)
    # A linear model sweeps on the exact discretisation: the peak level is its crisp
    # run. The vmapped and the single run differ by ≈ 1e-8 of the peak (measured: 3e-14 m;
    # XLA orders the batched products differently); the path's own accuracy is 1e-6.
    crisp = jaxhex.simulate_linear(prototype, EXC, TS).X
    tol = 1e-7 * float(np.max(np.abs(np.asarray(crisp))))
    np.testing.assert_allclose(general.lower[2], crisp, rtol=0, atol=tol)
    np.testing.assert_allclose(general.upper[2], crisp, rtol=0, atol=tol)


def test_monte_carlo_inside_transformation_envelope_while_monotonic(sweeps):
    # In the first 10 ms the pole's x, y respond monotonically to C: the transformation
    # method is exact there, so every Monte-Carlo member of the α-cut lies inside.
    _, general, samples = sweeps
    window = slice(0, 20)
    for j, a in enumerate((0.0, 0.5)):
        out = samples[a][:, window, :2]
        scale = np.max(np.abs(out))
        over = np.max(out - general.upper[j, window, :2]) / scale
        under = np.max(general.lower[j, window, :2] - out) / scale
        print(f"α = {a}: MC beyond the transformation envelope by {max(over, under):.1e}")
        assert over <= 1e-12 and under <= 1e-12


def test_exact_path_sweep_equals_the_adaptive_one(prototype, sweeps):
    # The same sweep on the adaptive solver at tight tolerance: the envelopes agree to
    # the fast path's accuracy (relative to each channel's peak).
    _, general, _ = sweeps
    adaptive = jaxhex.fuzzy_sweep(
        prototype,
        EXC,
        TS,
        [C_FUZZY],
        ALPHAS,
        chunk=8,
        path="adaptive",
        rtol=1e-11,
        atol=1e-16,
        progress=False,
    )
    scale = np.max(np.abs(adaptive.upper), axis=(0, 1))
    for a, b in ((general.lower, adaptive.lower), (general.upper, adaptive.upper)):
        assert np.max(np.abs(a - b) / scale) < 1e-6


def test_exact_path_members_are_the_exact_discretisation(prototype, sweeps):
    # A linear model's members (chunk of 8, compiled by the fixture) are simulate_linear's
    # trajectories to rounding, not an adaptive solve's (which differs at ≈ 1e-9).
    members = np.array([[0.8e6], [1.0e6], [1.2e6]])
    out, computed = jaxhex.evaluate_members(
        prototype, EXC, TS, [C_FUZZY], members, chunk=8, progress=False
    )
    assert computed == 3
    for row, got in zip(members, out):
        ref = jaxhex.simulate_linear(jaxhex.set_parameter(prototype, "C", None, row[0]), EXC, TS).X
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_exact_members_one_at_a_time_equal_the_vmapped_simulation(prototype):
    # The exact path maps members one at a time over a shared, compacted input plan
    # (repeated kinks and unused input channels dropped). It must equal the vmapped
    # simulate_linear of every member: here pulses in two rods, off the sample grid and
    # inside the record (kinks split samples; a kink listed for all six rods repeats).
    exc = jaxhex.Excitation(jaxhex.HalfSine(np.array([10e-6, 0, 0, -4e-6, 0, 0]), 1.13e-3, 0.37e-3))
    params = [C_FUZZY, FuzzyParameter("c_h", 2.4e6, 3e6, 3.6e6)]
    rows = np.array([[0.8e6, 2.5e6], [1.0e6, 3.0e6], [1.2e6, 3.5e6], [0.9e6, 2.4e6]])
    out, _ = jaxhex.evaluate_members(prototype, exc, TS, params, rows, chunk=4, progress=False)

    def one(v):
        return jaxhex.simulate_linear(jaxhex.apply_parameters(prototype, params, v), exc, TS).X

    ref = np.asarray(eqx.filter_jit(jax.vmap(one))(jnp.asarray(rows)))
    plan, channels = compact_plan(input_plan(exc, TS))
    assert channels == (0, 3, 6, 9) and plan.head.active.shape[0] == 2  # 12 kinks, 2 kept
    assert np.max(np.abs(out - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_second_sweep_call_does_not_recompile(prototype, sweeps):
    # The fixture's sweeps traced the batched solve for chunks of 8 members of one
    # parameter. Another sweep of that shape — other triangle, other α-levels, other
    # tolerances — reuses the compiled function: the trace count does not move.
    traced = eqx.debug.get_num_traces(members_module._member_outputs)
    assert traced >= 1
    other = FuzzyParameter("C", 0.8e6, 0.95e6, 1.2e6)
    result = jaxhex.fuzzy_sweep(
        prototype, EXC, TS, [other], (0.0, 0.25), chunk=8, rtol=1e-9, atol=1e-13, progress=False
    )
    assert result.n_evaluated == result.members.shape[0] > 0
    assert eqx.debug.get_num_traces(members_module._member_outputs) == traced


@pytest.mark.slow
def test_alpha_level_optimisation_finds_what_the_vertex_method_misses(prototype, sweeps):
    vertex, general, samples = sweeps
    mc = samples[0.0]
    channel = 0  # x
    scale = np.max(np.abs(mc[:, :, channel]))
    miss = (
        np.maximum(
            mc[:, :, channel].max(0) - vertex.upper[0, :, channel],
            vertex.lower[0, :, channel] - mc[:, :, channel].min(0),
        )
        / scale
    )
    t_star = int(np.argmax(miss))
    assert miss[t_star] > 0.05  # the vertex envelope misses ≥ 5 % of the peak here
    starts = np.array([[0.75e6], [0.875e6], [1.0e6], [1.125e6], [1.25e6]])  # (b)'s grid
    lower, upper, arg_lo, arg_hi = jaxhex.alpha_level_optimisation(
        prototype,
        EXC,
        TS,
        [C_FUZZY],
        0.0,
        [t_star],
        channel,
        starts=starts,
        steps=25,
    )
    y = mc[:, t_star, channel]
    print(
        f"t* = {float(TS[t_star]) * 1e3:.1f} ms: vertex [{vertex.lower[0, t_star, 0]:.4e}, "
        f"{vertex.upper[0, t_star, 0]:.4e}], MC [{y.min():.4e}, {y.max():.4e}], "
        f"α-level optimisation [{lower[0]:.4e}, {upper[0]:.4e}] at C = {arg_lo[0, 0]:.4e}, "
        f"{arg_hi[0, 0]:.4e} N/m"
    )
    tol = 1e-6 * scale
    assert lower[0] <= y.min() + tol and y.max() <= upper[0] + tol  # contains the sample
    assert lower[0] <= general.lower[0, t_star, 0] + tol  # never worse than its starts
    assert upper[0] >= general.upper[0, t_star, 0] - tol
    widened = (vertex.lower[0, t_star, 0] - lower[0]) + (upper[0] - vertex.upper[0, t_star, 0])
    assert widened > 0.05 * scale  # and it finds what the vertex method missed
    # The optimum lies inside the cut, not at a corner: the response is not monotonic.
    inner = [v for v in (arg_lo[0, 0], arg_hi[0, 0]) if 0.75e6 + 1e3 < v < 1.25e6 - 1e3]
    assert inner
    # A second call of the same shapes (another α, tolerance and channel) reuses the
    # compiled gradient: no new trace.
    traced = eqx.debug.get_num_traces(sweep_module._bound_values_and_grads)
    jaxhex.alpha_level_optimisation(
        prototype, EXC, TS, [C_FUZZY], 0.5, [t_star], 1, starts=starts, steps=1, rtol=1e-9
    )
    assert eqx.debug.get_num_traces(sweep_module._bound_values_and_grads) == traced


def test_influence_shares(prototype):
    params = [C_FUZZY, FuzzyParameter("c_h", 2.997e6, 3.0e6, 3.003e6)]  # ±0.1 %
    ts = jnp.linspace(0.0, 0.01, 21)
    res = jaxhex.fuzzy_sweep(
        prototype, EXC, ts, params, (0.0, 1.0), method="vertex", chunk=4, progress=False
    )
    shares = res.influence[0]
    np.testing.assert_allclose(shares.sum(axis=0), 1.0, rtol=1e-12)
    print("influence shares at α = 0 (C, c_h) per channel:", np.round(shares, 4).tolist())
    assert np.all(shares[0] > 0.9)  # the wide stiffness dominates the narrow hinge
    assert np.all(res.influence[1] == 0)  # α = 1: no spread, no influence


def test_interrupted_sweep_resumes_byte_for_byte(prototype, tmp_path, monkeypatch):
    params = [C_FUZZY, FuzzyParameter("xi", 0.003, 0.005, 0.008)]
    ts = jnp.linspace(0.0, 0.005, 11)
    kw = dict(method="transformation", chunk=4, rtol=1e-8, atol=1e-12)

    full = jaxhex.fuzzy_sweep(
        prototype, EXC, ts, params, ALPHAS, workdir=tmp_path / "a", progress=False, **kw
    )
    full.save(tmp_path / "full.npz")

    calls = {"n": 0}
    real = members_module._progress

    def interrupt_after_two(*args, **kwargs):
        real(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt  # as if the user pressed Ctrl-C after chunk 2

    monkeypatch.setattr(members_module, "_progress", interrupt_after_two)
    with pytest.raises(KeyboardInterrupt):
        jaxhex.fuzzy_sweep(
            prototype, EXC, ts, params, ALPHAS, workdir=tmp_path / "b", progress=True, **kw
        )
    monkeypatch.setattr(members_module, "_progress", real)
    saved = sorted(p.name for p in (tmp_path / "b").glob("chunk_*.npz"))
    assert saved == ["chunk_00000.npz", "chunk_00001.npz"]
    assert not list((tmp_path / "b").glob(".*.tmp"))  # nothing half-written

    resumed = jaxhex.fuzzy_sweep(
        prototype, EXC, ts, params, ALPHAS, workdir=tmp_path / "b", progress=False, **kw
    )
    assert resumed.n_evaluated == full.members.shape[0] - 8  # two chunks of 4 reused
    resumed.save(tmp_path / "resumed.npz")
    assert (tmp_path / "resumed.npz").read_bytes() == (tmp_path / "full.npz").read_bytes()

    with pytest.raises(ValueError, match="different sweep"):
        jaxhex.fuzzy_sweep(
            prototype, EXC, ts, params[:1], ALPHAS, workdir=tmp_path / "b", progress=False, **kw
        )


def test_bad_specifications(prototype):
    with pytest.raises(ValueError, match="unknown fuzzy parameter"):
        FuzzyParameter("stiffness", 1, 2, 3)
    with pytest.raises(ValueError, match="left ≤ peak ≤ right"):
        FuzzyParameter("C", 1.0, 3.0, 2.0)
    with pytest.raises(ValueError, match="rods must be distinct"):
        FuzzyParameter("C", 1.0, 2.0, 3.0, rods=(1, 1))
    with pytest.raises(ValueError, match="does not exist"):
        jaxhex.fuzzy_sweep(
            prototype, EXC, TS[:5], [FuzzyParameter("C_m", 1, 2, 3)], (0.0,), progress=False
        )


def test_sweep_command(tmp_path):
    from jaxhex.cli import main

    out, png = tmp_path / "s.npz", tmp_path / "s.png"
    code = main(
        [
            "sweep",
            "--fuzzy",
            "C=0.9e6/1e6/1.1e6@1",
            "--alpha",
            "0,1",
            "--duration",
            "0.01",
            "--chunk",
            "4",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert code == 0
    data = jaxhex.load_npz(out)
    assert data["lower"].shape == (2, 21, 6) and data["labels"].tolist() == ["C@1"]
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["sweep", "--out", str(out)]) == 2  # prototype has no fuzzy stiffness


SEVEN = (
    "C=0.9e6/1e6/1.1e6;c_h=2.5e6/3e6/3.5e6;xi=0.001/0.002/0.003;m_j=0.1/0.2/0.3;"
    "mass=1/2/3;h_h=1/2/3;b_r=1/2/3"
)


def test_sweep_member_guard_in_the_library(prototype):
    params = [
        jaxhex.FuzzyParameter(t.split("=")[0], *map(float, t.split("=")[1].split("/")))
        for t in SEVEN.split(";")
    ]
    start = time.perf_counter()
    with pytest.raises(jaxhex.InputError, match="params × alphas: 7 fuzzy parameter"):
        jaxhex.fuzzy_sweep(
            prototype, jaxhex.Excitation(), np.linspace(0, 0.01, 21), params, np.linspace(0, 1, 11)
        )
    assert time.perf_counter() - start < 5


@pytest.mark.parametrize("method", ["transformation", "vertex"])
def test_member_count_is_the_number_of_distinct_members(method):
    """The count from the α-cuts alone equals the distinct rows the sweep builds."""
    params = [
        jaxhex.FuzzyParameter("C", 0.9e6, 1e6, 1.1e6),
        jaxhex.FuzzyParameter("xi", 0.001, 0.002, 0.004),
        jaxhex.FuzzyParameter("c_h", 2e6, 3e6, 3e6 + 1.0),
    ]
    alphas = [0.0, 0.3, 0.5, 1.0]
    per_level = _cut_points(params, alphas, method)
    corners = _cut_points(params, alphas, "vertex")
    rows = np.concatenate(per_level + corners)
    members, n_rows = member_count(params, alphas, method)
    assert members == np.unique(rows, axis=0).shape[0]
    assert n_rows == rows.shape[0]
    if method == "transformation":
        assert members == 7**3  # 2·4 − 1 points per parameter


def test_influence_at_the_peak_level_is_zero_as_documented():
    """At α = 1 every cut is its peak: one member, no spread, every share 0 (the docs
    said the shares sum to 1; they do where the output spreads)."""
    corners = np.array(list(itertools.product([1.0, 2.0], [3.0, 4.0])))
    outputs = np.stack([np.full((5, 2), 2 * a + b) for a, b in corners])  # 2a + b
    shares = _influence(outputs, corners, 2)
    np.testing.assert_allclose(shares, [[2 / 3, 2 / 3], [1 / 3, 1 / 3]], rtol=1e-12)
    peak = _influence(outputs[:1], corners[:1], 2)
    assert np.array_equal(peak, np.zeros((2, 2)))
    doc = (Path(__file__).resolve().parents[1] / "docs" / "files.md").read_text()
    assert "at α = 1 every parameter is at its peak" in doc
