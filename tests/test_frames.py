"""The `frames` extra: records, trajectories, identification results and modes to and
from pandas data frames; trajectories and sweeps as xarray Datasets. Round trips keep
values, labels and units."""

import numpy as np
import pytest

import jaxhex

pd = pytest.importorskip("pandas")
xr = pytest.importorskip("xarray")
POSE = ("x", "y", "z", "psi", "theta", "phi")


@pytest.fixture(scope="module")
def record():
    return jaxhex.load_record(jaxhex.example_record("impulse_linear"))


def test_record_round_trip(record):
    frame = record.to_dataframe()
    assert frame.index.name == "t" and list(frame.columns) == list(record.channels)
    assert frame.attrs["units"] == {"t": "s", **{c: "m" for c in record.channels}}
    sensors = {s.name: s for s in record.sensors}
    back = jaxhex.Record.from_dataframe(frame, sensors=sensors, excitation=record.excitation)
    assert back.channels == record.channels and back.dt == record.dt
    np.testing.assert_array_equal(np.asarray(back.values), np.asarray(record.values))
    np.testing.assert_array_equal(np.asarray(back.ts), np.asarray(record.ts))
    assert back.channel_units() == record.channel_units()
    # A column named t works as well as the index; units other than SI are refused.
    flat = frame.reset_index()
    assert jaxhex.Record.from_dataframe(flat, sensors=sensors).channels == record.channels
    micro = frame * 1e6
    micro.attrs = {"units": {**frame.attrs["units"], "s1": "µm"}}
    with pytest.raises(jaxhex.InputError, match="µm"):
        jaxhex.Record.from_dataframe(micro, sensors=sensors)


def test_record_from_a_plain_frame_of_pose_channels():
    ts = np.arange(100) * 1e-3
    frame = pd.DataFrame({"t": ts, "x": 1e-6 * np.sin(ts), "psi": 1e-6 * np.cos(ts)})
    rec = jaxhex.Record.from_dataframe(frame, pose_noise={"x": 1e-7})
    assert rec.channels == ("x", "psi") and rec.channel_units() == {"x": "m", "psi": "rad"}
    np.testing.assert_array_equal(np.asarray(rec.values[:, 1]), frame["psi"].to_numpy())
    with pytest.raises(jaxhex.RecordError, match="not a measured channel"):
        jaxhex.Record.from_dataframe(frame.assign(speed=0.0))


def _trajectory(elongation=True):
    ts = np.linspace(0.0, 0.01, 21)
    X = np.column_stack([np.sin(1e2 * ts + k) * 10.0 ** -(6 + k % 2) for k in range(6)])
    rods = {"elongation": np.cos(np.outer(ts, np.arange(1, 7)))} if elongation else {}
    frame = pd.DataFrame({c: X[:, k] for k, c in enumerate(POSE)}, index=ts)
    frame.index.name = "t"
    for k in range(6):
        if elongation:
            frame[f"elongation{k + 1}"] = rods["elongation"][:, k]
    return jaxhex.Trajectory.from_dataframe(frame), ts, X, rods


def test_trajectory_round_trips():
    traj, ts, X, rods = _trajectory()
    assert traj.hinge_force is None and bool(traj.ok)
    np.testing.assert_array_equal(np.asarray(traj.X), X)
    frame = jaxhex.to_dataframe(traj)
    assert frame.attrs["units"]["psi"] == "rad" and frame.attrs["units"]["elongation3"] == "m"
    back = jaxhex.Trajectory.from_dataframe(frame)
    np.testing.assert_array_equal(np.asarray(back.X), X)
    np.testing.assert_array_equal(np.asarray(back.elongation), rods["elongation"])
    ds = jaxhex.to_xarray(traj)
    assert list(ds["unit"].values) == ["m", "m", "m", "rad", "rad", "rad"]
    assert ds["t"].attrs["units"] == "s" and ds["elongation"].attrs["units"] == "m"
    np.testing.assert_array_equal(ds["X"].sel(channel="theta").values, X[:, 4])
    again = jaxhex.Trajectory.from_xarray(ds)
    np.testing.assert_array_equal(np.asarray(again.X), X)
    np.testing.assert_array_equal(np.asarray(again.ts), ts)
    np.testing.assert_array_equal(np.asarray(again.elongation), rods["elongation"])


def test_sweep_as_dataset_and_netcdf(tmp_path):
    rng = np.random.default_rng(1)
    L, n, k, m = 3, 7, 2, 2
    lower = rng.standard_normal((L, n, k))
    result = jaxhex.SweepResult(
        alphas=np.array([0.0, 0.5, 1.0]),
        ts=np.linspace(0, 0.01, n),
        channels=("x", "psi"),
        labels=("C_m", "C_a"),
        lower=lower,
        upper=lower + 1.0,
        influence=rng.random((L, m, k)),
        members=rng.random((5, m)),
        n_evaluated=5,
        wall_time=1.5,
    )
    ds = result.to_xarray()
    assert ds["lower"].dims == ("alpha", "t", "channel")
    assert list(ds["unit"].values) == ["m", "rad"] and ds["t"].attrs["units"] == "s"
    np.testing.assert_array_equal(ds["upper"].sel(channel="psi").values, lower[:, :, 1] + 1)
    back = jaxhex.SweepResult.from_xarray(ds)
    for field in ("alphas", "ts", "lower", "upper", "influence", "members"):
        np.testing.assert_array_equal(getattr(back, field), getattr(result, field))
    assert back.channels == result.channels and back.labels == result.labels
    pytest.importorskip("scipy.io")  # xarray's netCDF3 writer
    path = tmp_path / "sweep.nc"
    ds.to_netcdf(path, engine="scipy")
    with xr.open_dataset(path, engine="scipy") as read:
        again = jaxhex.SweepResult.from_xarray(read.load())
    np.testing.assert_array_equal(again.lower, result.lower)
    assert again.channels == result.channels and again.n_evaluated == 5


def _identification():
    labels = ("C", "c_h")
    return jaxhex.Identification(
        outcome=jaxhex.Outcome.CONVERGED,
        message="",
        labels=labels,
        estimate=np.array([1.0e6, 2.0e6]),
        start=np.array([1.3e6, 2.2e6]),
        standard_error=np.array([1e3, 2e3]),
        interval=np.array([[0.998e6, 1.002e6], [1.996e6, 2.004e6]]),
        standard_error_scaled=np.array([1.1e3, 2.1e3]),
        interval_scaled=np.array([[0.9978e6, 1.0022e6], [1.9958e6, 2.0042e6]]),
        error_basis="nominal",
        correlation=np.eye(2),
        jacobian_singular_values=np.ones(2),
        held={"xi": {"value": 0.01, "reason": "not determined"}},
        chi2=100.0,
        dof=100,
        misfit_band=(0.6, 1.4),
        residual_rms=np.ones(1),
        gain=0.0,
        cost=50.0,
        cost_history=(60.0, 50.0),
        n_residuals=102,
        fitted=(np.zeros((3, 1)),),
        path="exact",
        steps=3,
        starts=1,
        starts_converged=1,
        starts_at_best=1,
        restarts=0,
        strategy=(),
        priors={},
        warnings=(),
        wall_time=1.0,
    )


def test_identification_estimates_frame():
    res = _identification()
    frame = res.to_dataframe()
    assert list(frame.index) == ["C", "c_h", "xi"] and frame.index.name == "parameter"
    np.testing.assert_array_equal(frame["estimate"].to_numpy()[:2], res.estimate)
    np.testing.assert_array_equal(frame.loc["c_h", ["lower", "upper"]], res.interval[1])
    assert frame.loc["xi", "held"] and frame.loc["xi", "estimate"] == 0.01
    assert frame.attrs["units"] == {"C": "N/m", "c_h": "N/m", "xi": "1"}
    assert frame.attrs["outcome"] == "converged" and frame.attrs["chi2_per_dof"] == 1.0
    assert dict(zip(frame.index, frame["estimate"])) == res.values()


def test_modes_frame(prototype):
    modes = jaxhex.modes(prototype)
    frame = jaxhex.to_dataframe(modes, shapes=True)
    assert frame.index[0] == 1 and len(frame) == len(modes.frequency)
    np.testing.assert_array_equal(frame["frequency"].to_numpy(), np.asarray(modes.frequency))
    np.testing.assert_array_equal(frame["shape_theta"].to_numpy(), np.asarray(modes.shape[4]))
    assert (
        frame.attrs["units"]["frequency"] == "Hz" and frame.attrs["units"]["damping_ratio"] == "1"
    )


def test_no_frame_form_is_a_clear_error():
    with pytest.raises(jaxhex.InputError, match="no data-frame form of a int"):
        jaxhex.to_dataframe(3)
