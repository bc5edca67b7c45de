"""Modal identification (ERA) of records, the pairing of model and measured modes, the
modal start, and the `jaxhex modal` command."""

import json
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from jaxhex._identification._modal_id import mac
from jaxhex.cli import main

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"
HARMONIC = ROOT / "data" / "records" / "robustness" / "r03_proto_harmonic_linear.csv"

# Three modes (Hz, 1) seen by four pose channels; complex shapes (non-proportional damping).
F = np.array([12.0, 31.5, 47.0])
ZETA = np.array([0.02, 0.05, 0.08])
SHAPES = np.array(
    [
        [1.0, 0.3 + 0.1j, -0.2],
        [0.5 - 0.2j, 1.0, 0.4],
        [-0.3, 0.6, 1.0 + 0.3j],
        [0.2, -0.8 + 0.2j, 0.5],
    ]
)


def decay_record(noise: float = 0.0, seed: int = 0, dt: float = 1e-3, n: int = 800):
    """A free decay `Σ Re(a_j φ_j e^{λ_j t})` sampled at `dt` (m, rad), exact modes `F`,
    `ZETA`, `SHAPES`, plus white noise of σ `noise`."""
    ts = np.arange(n) * dt
    lam = -ZETA * 2 * np.pi * F + 1j * 2 * np.pi * F * np.sqrt(1 - ZETA**2)
    amp = np.array([1e-5, 6e-6 * np.exp(0.7j), 4e-6 * np.exp(-1.1j)])
    y = np.real(np.exp(np.outer(ts, lam)) * amp @ SHAPES.T)
    y = y + noise * np.random.default_rng(seed).standard_normal(y.shape)
    names = ("x", "y", "z", "psi")
    return jaxhex.Record.from_arrays(ts, {c: y[:, i] for i, c in enumerate(names)})


def matched(found, f):
    """Index of the identified mode nearest each frequency of `f`."""
    return np.array([int(np.argmin(np.abs(found.frequency - x))) for x in f])


def test_era_recovers_exact_modes_noise_free():
    found = jaxhex.modal_identify(decay_record())
    assert len(found.frequency) == 3, found.summary()
    np.testing.assert_allclose(found.frequency, F, rtol=1e-8)
    np.testing.assert_allclose(found.damping_ratio, ZETA, rtol=1e-6)
    assert np.all(np.diag(mac(found.shape, SHAPES)) > 1 - 1e-10)
    assert found.t_start == 0.0 and np.all(found.count >= found.tolerances["min_count"])
    # The diagram has every pole of every order; the stable ones include the modes'.
    assert found.pole_frequency.shape == found.pole_order.shape == found.pole_stable.shape
    assert found.pole_stable.sum() >= found.count.sum()


def test_era_with_noise_within_stated_tolerance():
    """σ = 2 % of the largest amplitude: f within 0.3 %, ζ within 10 % (relative)."""
    for seed in range(2):
        found = jaxhex.modal_identify(decay_record(noise=2e-7, seed=seed))
        j = matched(found, F)
        np.testing.assert_allclose(found.frequency[j], F, rtol=3e-3)
        np.testing.assert_allclose(found.damping_ratio[j], ZETA, rtol=0.1)
        assert np.all(np.diag(mac(found.shape[:, j], SHAPES)) > 0.99)
        assert np.all(found.frequency_std[j] > 0)


def test_era_refuses_a_record_without_free_decay():
    with pytest.raises(jaxhex.InputError, match="free decay"):
        jaxhex.modal_identify(jaxhex.load_record(HARMONIC), method="era")
    with pytest.raises(jaxhex.InputError, match="unknown channel"):
        jaxhex.modal_identify(decay_record(), channels=["s9"])


@pytest.fixture(scope="module")
def impulse():
    record = jaxhex.load_record(RECORD)
    model = jaxhex.record_model(record)
    return record, model, jaxhex.modes(model)


@pytest.mark.slow
def test_era_on_the_models_own_record_matches_modes(impulse):
    record, model, md = impulse
    free = jaxhex.parse_free("C")
    clean = jaxhex.predict_records(
        [record], free, [free[0].value_in(model)], model=model, path="exact"
    )[0]
    sim = jaxhex.Record.from_arrays(
        record.ts,
        {c: clean[:, i] for i, c in enumerate(record.channels)},
        excitation=record.excitation,
        sensors={s.name: s for s in record.sensors},
    )
    found = jaxhex.modal_identify(sim)
    platform = np.flatnonzero(np.asarray(md.platform_share) > 0.5)
    f = np.asarray(md.frequency)[platform]
    j = matched(found, f)
    np.testing.assert_allclose(found.frequency[j], f, rtol=1e-5)
    np.testing.assert_allclose(
        found.damping_ratio[j], np.asarray(md.damping_ratio)[platform], rtol=1e-4
    )


def test_cli_modal_writes_json_and_png_and_recovers_the_platform_modes(tmp_path, capsys, impulse):
    _, _, md = impulse
    out, plot = tmp_path / "modes.json", tmp_path / "stab.png"
    assert main(["modal", str(RECORD), "--out", str(out), "--plot", str(plot)]) == 0
    table = capsys.readouterr().out
    assert "f_n (Hz)" in table
    data = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}"))
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    found = np.array(data["frequency"])
    platform = np.flatnonzero(np.asarray(md.platform_share) > 0.5)
    f = np.asarray(md.frequency)[platform]
    # Five of the six platform modes (the 87.6 Hz one carries 0.5 % of the energy and
    # is not resolved at this noise), each within 0.5 % of the model's.
    err = np.array([np.min(np.abs(found / x - 1)) for x in f])
    assert np.sum(err < 5e-3) >= 5, err
    assert len(data["shape_real"]) == 6 and len(data["pole_order"]) == len(data["pole_stable"])


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["modal", str(HARMONIC), "--out", "m.json", "--method", "era"], "free decay"),
        (["modal", str(RECORD), "--method", "n4sid"], "--method"),
        (["modal", str(RECORD), "--out", "m.csv"], "--out"),
        (["modal", str(RECORD), "--plot", "m.gif"], "m.gif"),
        (["modal", "missing.csv"], "missing.csv"),
        (["modal", str(RECORD), "--max-order", "1"], "--max-order"),
    ],
)
def test_cli_modal_refuses_bad_input(argv, fragment, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def forced_record(noise: float = 0.0, n: int = 800, dt: float = 1e-3):
    """The modes `F`, `ZETA` as a discrete system driven through rod 1's drive by a
    random sampled input (no free decay): `x_{k+1} = A x_k + B d_k`, four channels
    `y_k = C x_k` (m)."""
    rng = np.random.default_rng(7)
    mu = np.exp((-ZETA * 2 * np.pi * F + 1j * 2 * np.pi * F * np.sqrt(1 - ZETA**2)) * dt)
    a = np.zeros((6, 6))
    for j, z in enumerate(mu):
        a[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = [[z.real, -z.imag], [z.imag, z.real]]
    b, c = rng.standard_normal(6), rng.standard_normal((4, 6))
    ts = np.arange(n) * dt
    d = 1e-5 * rng.standard_normal(n)
    x, y = np.zeros(6), np.zeros((n, 4))
    for k in range(n):
        y[k] = c @ x
        x = a @ x + b * d[k]
    y = y + noise * np.random.default_rng(8).standard_normal(y.shape)
    drive = np.zeros((n, 6))
    drive[:, 0] = d
    exc = jaxhex.Excitation(drive=jaxhex.Sampled(ts, drive))
    names = ("x", "y", "z", "psi")
    return jaxhex.Record.from_arrays(ts, {c: y[:, i] for i, c in enumerate(names)}, excitation=exc)


def test_okid_recovers_exact_modes_of_a_forced_record():
    record = forced_record()
    with pytest.raises(jaxhex.InputError, match="free decay"):
        jaxhex.modal_identify(record, method="era")
    found = jaxhex.modal_identify(record)
    assert found.method == "OKID" and len(found.frequency) == 3, found.summary()
    np.testing.assert_allclose(found.frequency, F, rtol=1e-6)
    np.testing.assert_allclose(found.damping_ratio, ZETA, rtol=1e-5)
    noisy = jaxhex.modal_identify(forced_record(noise=1.5e-6))  # 1–3 % of the channels' RMS
    j = matched(noisy, F)
    np.testing.assert_allclose(noisy.frequency[j], F, rtol=5e-3)
    np.testing.assert_allclose(noisy.damping_ratio[j], ZETA, rtol=0.15)
