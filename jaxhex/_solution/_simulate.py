"""Simulation: one entry point from (model, excitation, output times) to a trajectory."""

from __future__ import annotations

from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._base import _validation as check
from .._base._compile import jit
from .._base._errors import InputError
from .._base._frames import channel_dataset, check_units, frame_times, pose_unit, time_frame
from .._physics._excitation import Excitation
from .._physics._model import Hexapod, State
from .._physics._observation import POSE_CHANNELS
from .._physics._stiffness import AbstractStiffness, LinearStiffness

OUTPUTS = ("hinge_force", "midsection", "elongation", "state")
# Reverse-mode checkpoints of the default adjoint: solves up to this many steps are
# differentiated without recomputation; each costs one solver state (≈ 1 kB here).
CHECKPOINTS = 16_384


class SimulationError(RuntimeError):
    """A solve failed: the step limit was hit, or the state became non-finite."""


class Trajectory(eqx.Module):
    """The result of `simulate`.

    - `ts`: output times (s), shape `(n,)`.
    - `X`: platform coordinates `(x, y, z, ψ, θ, φ)` (m, rad), shape `(n, 6)`.
    - `hinge_force`, `midsection`, `elongation`: `(n, 6)` (N, m, m) when requested.
    - `state`: the full `State` at each output time when requested (leading axis n).
    - `result`: diffrax's result code; `ok`: True if the solve succeeded and every
      output is finite; `num_steps`, `num_rejected`: accepted and rejected steps.
    """

    ts: Float[Array, " n"]
    X: Float[Array, "n 6"]
    hinge_force: Float[Array, "n 6"] | None
    midsection: Float[Array, "n 6"] | None
    elongation: Float[Array, "n 6"] | None
    state: State | None
    result: diffrax.RESULTS
    ok: Array
    num_steps: Int[Array, ""]
    num_rejected: Int[Array, ""]

    def _columns(self) -> tuple[dict, dict]:
        """`({name: samples}, {name: unit})`: `x … phi`, then each requested per-rod
        output as `hinge_force1 … 6` (N), `midsection1 …` (m), `elongation1 …` (m)."""
        columns = {c: np.asarray(self.X[:, k]) for k, c in enumerate(POSE_CHANNELS)}
        units = {c: pose_unit(c) for c in POSE_CHANNELS}
        for field, unit in _ROD_OUTPUTS.items():
            value = getattr(self, field)
            if value is not None:
                for k in range(6):
                    columns[f"{field}{k + 1}"] = np.asarray(value[:, k])
                    units[f"{field}{k + 1}"] = unit
        return columns, units

    def to_dataframe(self):
        """The trajectory as a `pandas.DataFrame` indexed by `t` (s): `x … phi` (m,
        rad) and the requested rod outputs, SI units in `attrs["units"]` (the `frames`
        extra). `Trajectory.from_dataframe` reads it back."""
        columns, units = self._columns()
        return time_frame(self.ts, columns, units)

    def to_xarray(self):
        """The trajectory as an `xarray.Dataset`: `X` over `(t, channel)` (channels
        `x … phi`, each with its `unit` coordinate), rod outputs over `(t, rod)`, `t`
        in s (the `frames` extra). `Trajectory.from_xarray` reads it back."""
        variables = {"X": (("t", "channel"), np.asarray(self.X))}
        units = {"X": "m, rad (see unit)"}
        for field, unit in _ROD_OUTPUTS.items():
            if getattr(self, field) is not None:
                variables[field] = (("t", "rod"), np.asarray(getattr(self, field)))
                units[field] = unit
        coords = {"t": np.asarray(self.ts), "channel": list(POSE_CHANNELS)}
        if len(variables) > 1:
            coords["rod"] = np.arange(1, 7)
        ds = channel_dataset(
            coords, variables, [pose_unit(c) for c in POSE_CHANNELS], variable_units=units
        )
        ds["t"].attrs["units"] = "s"
        return ds

    @classmethod
    def from_dataframe(cls, frame) -> Trajectory:
        """A `Trajectory` of data (times in the index `t` or a column `t`, s; columns
        `x … phi` and optional rod outputs, SI as `to_dataframe` writes them). Not a
        solve: `ok` is True and the step counts are 0."""
        columns, units = {c: None for c in POSE_CHANNELS}, {c: pose_unit(c) for c in POSE_CHANNELS}
        check_units(frame, units, "Trajectory.from_dataframe")
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise InputError(f"Trajectory.from_dataframe: no column(s) {missing}")
        ts = frame_times(frame, "Trajectory.from_dataframe")
        rods = {
            f: np.column_stack([frame[f"{f}{k}"] for k in range(1, 7)])
            for f in _ROD_OUTPUTS
            if f"{f}1" in frame.columns
        }
        X = np.column_stack([frame[c] for c in POSE_CHANNELS])
        return _data_trajectory(ts, X, rods)

    @classmethod
    def from_xarray(cls, ds) -> Trajectory:
        """The inverse of `to_xarray` (channels in `x … phi` order, SI)."""
        X = ds["X"].transpose("t", "channel").sel(channel=list(POSE_CHANNELS))
        if "unit" in X.coords and list(X.coords["unit"].values) != [
            pose_unit(c) for c in POSE_CHANNELS
        ]:
            raise InputError(f"Trajectory.from_xarray: units {list(X.coords['unit'].values)}")
        rods = {f: np.asarray(ds[f].transpose("t", "rod")) for f in _ROD_OUTPUTS if f in ds}
        return _data_trajectory(np.asarray(ds["t"]), np.asarray(X), rods)


_ROD_OUTPUTS = {"hinge_force": "N", "midsection": "m", "elongation": "m"}


def _data_trajectory(ts, X, rods) -> Trajectory:
    return Trajectory(
        jnp.asarray(ts, dtype=float),
        jnp.asarray(X, dtype=float),
        *(None if rods.get(f) is None else jnp.asarray(rods[f], dtype=float) for f in _ROD_OUTPUTS),
        None,
        diffrax.RESULTS.successful,
        jnp.asarray(True),
        jnp.asarray(0),
        jnp.asarray(0),
    )


def _flat_vector_field(unravel):
    def fn(t, y, args):
        model, excitation = args
        return _ravel(model.vector_field(t, unravel(y), excitation))

    return fn


def _ravel(tree) -> Array:
    return jnp.concatenate([jnp.ravel(leaf) for leaf in jax.tree_util.tree_leaves(tree)])


def _save(outputs, unravel):
    def fn(t, y, args):
        model, excitation = args
        y = unravel(y)
        out = model.outputs(t, y, excitation)
        saved = {"X": out["pose"]}
        for name in outputs:
            saved[name] = y if name == "state" else out[name]
        return saved

    return fn


@jit
def _solve(
    model, excitation, ts, y0, solver, controller, dt0, adjoint, max_steps, outputs, progress
):
    # The solver steps one flat vector, not the State PyTree: XLA:CPU's thunk runtime
    # pays per operation, and every Runge-Kutta stage, error norm and step update acts
    # leaf by leaf, so 8 leaves cost ≈ 3x the run time of one (experiments/bench/RESULTS.md).
    y0 = jax.tree_util.tree_map(lambda leaf: jnp.asarray(leaf, dtype=float), y0)
    flat0, unravel = jax.flatten_util.ravel_pytree(y0)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_flat_vector_field(unravel)),
        solver,
        ts[0],
        ts[-1],
        dt0,
        flat0,
        args=(model, excitation),
        saveat=diffrax.SaveAt(ts=ts, fn=_save(outputs, unravel)),
        stepsize_controller=controller,
        adjoint=adjoint,
        max_steps=max_steps,
        throw=False,
        progress_meter=progress,
    )
    ys = sol.ys
    leaves = jax.tree_util.tree_leaves(ys)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in leaves]))
    ok = (sol.result == diffrax.RESULTS.successful) & finite
    return (
        ys,
        sol.result,
        ok,
        sol.stats["num_accepted_steps"],
        sol.stats["num_rejected_steps"],
    )


def default_controller(
    excitation: Excitation, rtol: float | ArrayLike, atol: float | ArrayLike
) -> diffrax.AbstractStepSizeController:
    """`simulate`'s step-size controller: a PI controller at `rtol`, `atol` that steps to
    each kink of `excitation` (`excitation.breakpoints()`)."""
    # PI coefficients (0.3, 0.3): measured on the prototype, a third of the rejected
    # steps of the default I controller and ≈ 20 % less wall time at equal error.
    controller = diffrax.PIDController(
        rtol=jnp.asarray(rtol, dtype=float),
        atol=jnp.asarray(atol, dtype=float),
        pcoeff=0.3,
        icoeff=0.3,
    )
    jumps = excitation.breakpoints()
    if jumps.shape[0] > 0:
        # Step to each kink of the input (pulse ends, ramp corners) and restart the
        # FSAL stage there: otherwise the last stage before a jump in ḋ is reused
        # after it, and the controller rejects steps to find the kink.
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jumps)
    return controller


def default_solver(model: Hexapod) -> diffrax.AbstractSolver:
    """The solver `simulate` uses for `model` when none is given: decided by the rod
    stiffness laws the model holds (any system: a `Hexapod`, a `DampedHexapod`, a rig).

    Both are explicit: the rod modes are only mildly stiff on a resolved robot.

    - `diffrax.Dopri8()` (eighth order) for a linear rod law. The vector field is
      smooth, and high order pays: on the prototype (1 s at rtol 1e-8) it takes 3 635 +
      206 steps against Tsit5's 10 412 + 896, for 0.103 s against 0.160 s (medians of
      15 alternating runs; errors 4.4e-10 and 1.8e-10).
    - `diffrax.Tsit5()` (fifth order) for an amplitude-dependent (fuzzy) law, whose
      kinks at `A_1`, `A_2` cut the steps short. There the two took the same time
      within this machine's run-to-run spread (Dopri8 being 10–36× more accurate), so
      the fuzzy default stays the cheaper step.

    One run each on 2 CPU cores; experiments/bench/solver_choice.py measures all four
    cases (experiments/bench/RESULTS.md).
    """
    laws = [
        leaf
        for leaf in jax.tree_util.tree_leaves(
            model, is_leaf=lambda x: isinstance(x, AbstractStiffness)
        )
        if isinstance(leaf, AbstractStiffness)
    ]
    if laws and all(isinstance(law, LinearStiffness) for law in laws):
        return diffrax.Dopri8()
    return diffrax.Tsit5()


def simulate(
    model: Hexapod,
    excitation: Excitation,
    ts: Float[ArrayLike, " n"],
    *,
    y0: State | None = None,
    outputs: Sequence[str] = (),
    solver: diffrax.AbstractSolver | None = None,
    rtol: float | ArrayLike = 1e-8,
    atol: float | ArrayLike = 1e-12,
    stepsize_controller: diffrax.AbstractStepSizeController | None = None,
    dt0: float | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
    max_steps: int = 200_000,
    throw: bool = True,
    progress_meter: diffrax.AbstractProgressMeter | None = None,
) -> Trajectory:
    """Simulate the hexapod from `ts[0]` to `ts[-1]` and sample it at `ts`.

    **Arguments:**

    - `model`: a `Hexapod`.
    - `excitation`: an `Excitation` (drive length changes and base motion).
    - `ts`: output times (s), increasing; the solve starts at `ts[0]` from `y0`.
    - `y0`: initial `State`; default `model.rest_state()`.
    - `outputs`: extra outputs to save, any of `"hinge_force"`, `"midsection"`,
      `"elongation"`, `"state"` (the platform pose `X` is always saved).
    - `solver`: a diffrax solver; default `default_solver(model)`: `diffrax.Dopri8()`
      for a linear rod law, `diffrax.Tsit5()` otherwise. A solver with a
      `step_size(ts)` method (`jaxhex.SplitExponential`, `jaxhex.SwitchedExponential`)
      is stepped at that fixed size with `diffrax.ConstantStepSize` unless
      `stepsize_controller` is given; `ts` must then be uniform. For fuzzy rods at a
      required accuracy, `SwitchedExponential` is the faster path on robots with stiff
      rods (README, "Performance").
    - `rtol`, `atol`: tolerances of the default `PIDController` (arrays are fine and do
      not recompile on a new value); ignored if `stepsize_controller` is given. The
      state mixes m, m/s and modal coordinates (√kg·m): `atol` is absolute in those.
    - `stepsize_controller`: any diffrax step-size controller. The default is a
      `PIDController` wrapped in a `ClipStepSizeController` that steps to the
      excitation's kinks (`excitation.breakpoints()`); with a custom controller (e.g.
      `ConstantStepSize`) a kink inside a step costs first-order accuracy.
    - `dt0`: initial step (s); default chosen by diffrax.
    - `adjoint`: a diffrax adjoint; default `RecursiveCheckpointAdjoint` (reverse mode
      through the solver) with `min(max_steps, 16384)` checkpoints, so a solve of up to
      16384 steps is not recomputed. Use `diffrax.ForwardMode()` for `jax.jacfwd`.
    - `max_steps`: step limit (static).
    - `progress_meter`: a diffrax progress meter (e.g. `diffrax.TextProgressMeter()`)
      for long solves; default none.
    - `throw`: on failure (step limit reached, or a non-finite output), raise a
      `SimulationError` — or, under `jit`/`vmap`, an `EqxRuntimeError` at run time.
      With `throw=False` nothing is raised; inspect `trajectory.ok` (per member under
      `vmap`) and `trajectory.result`.

    **Returns:** a `Trajectory`.
    """
    _check_arguments(outputs, rtol, atol, max_steps, ts)
    ts = jnp.asarray(ts, dtype=float)
    y0 = model.rest_state() if y0 is None else y0
    solver = default_solver(model) if solver is None else solver
    stepsize_controller, dt0 = _stepping(
        solver, stepsize_controller, dt0, excitation, ts, rtol, atol
    )
    if adjoint is None:
        # diffrax's default keeps log2(max_steps) ≈ 18 checkpoints, so reverse mode
        # recomputes the solve many times (≈ 10x a forward solve for the 1 s prototype);
        # one checkpoint per step up to CHECKPOINTS makes it ≈ 2x (RESULTS.md, levers).
        adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=min(int(max_steps), CHECKPOINTS))
    ys, result, ok, n_acc, n_rej = _solve(
        model,
        excitation,
        ts,
        y0,
        solver,
        stepsize_controller,
        dt0,
        adjoint,
        int(max_steps),
        tuple(outputs),
        diffrax.NoProgressMeter() if progress_meter is None else progress_meter,
    )
    if throw:
        ys = _raise_on_failure(ys, ok, ts, result, n_acc, max_steps)
    return Trajectory(
        ts=ts,
        X=ys["X"],
        hinge_force=ys.get("hinge_force"),
        midsection=ys.get("midsection"),
        elongation=ys.get("elongation"),
        state=ys.get("state"),
        result=result,
        ok=ok,
        num_steps=n_acc,
        num_rejected=n_rej,
    )


def _check_arguments(outputs, rtol, atol, max_steps, ts) -> None:
    """Raises `ValueError` for an unknown output, a tolerance or step limit the command
    line would refuse, or concrete `ts` (s) that are not 1-D, finite and increasing."""
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise ValueError(f"simulate: unknown outputs {sorted(unknown)}; choose from {OUTPUTS}")
    # The command line's rules for the same arguments (concrete values only).
    check.array(rtol, "simulate: rtol", "open_unit", "a relative tolerance such as 1e-8")
    check.array(atol, "simulate: atol", "positive", "an absolute tolerance such as 1e-12")
    check.step_limit(max_steps, "simulate: max_steps")
    if not isinstance(ts, jax.core.Tracer):
        ts_np = np.asarray(ts, dtype=float)
        if ts_np.ndim != 1 or ts_np.shape[0] < 2:
            raise ValueError(
                f"simulate: ts must be 1-D with at least 2 times, got shape {ts_np.shape}"
            )
        if not np.all(np.isfinite(ts_np)) or not np.all(np.diff(ts_np) > 0):
            raise ValueError("simulate: ts must be finite and strictly increasing")


def _stepping(solver, stepsize_controller, dt0, excitation, ts, rtol, atol):
    """The step-size controller and initial step (s) of the solve, `(controller, dt0)`:
    the ones given, else a fixed-step solver's own step on uniform `ts`, else
    `default_controller`."""
    fixed_step = getattr(solver, "step_size", None)
    if stepsize_controller is None and fixed_step is not None:
        # A fixed-step solver (jaxhex.SplitExponential) names its own step: a whole
        # number of steps per output interval, so every output time is a step end.
        _check_uniform(ts)
        stepsize_controller = diffrax.ConstantStepSize()
        dt0 = fixed_step(ts) if dt0 is None else dt0
    if stepsize_controller is None:
        stepsize_controller = default_controller(excitation, rtol, atol)
    return stepsize_controller, dt0


def _raise_on_failure(ys, ok, ts, result, n_acc, max_steps):
    """`ys` as it is when a concrete solve succeeded (a failed one raises
    `SimulationError`); under tracing, `ys` with a run-time error where `ok` is false."""
    if isinstance(ok, jax.core.Tracer):
        msg = (
            "jaxhex.simulate failed: the solver reached max_steps or the state became "
            "non-finite (raise max_steps, check parameters, or use throw=False and "
            "inspect Trajectory.ok)"
        )
        return eqx.error_if(ys, jnp.logical_not(ok), msg)
    if not bool(np.all(np.asarray(ok))):
        raise SimulationError(_failure_message(ts, ys["X"], result, n_acc, max_steps))
    return ys


def _check_uniform(ts) -> None:
    if isinstance(ts, jax.core.Tracer):
        return
    steps = np.diff(np.asarray(ts))
    if np.max(np.abs(steps - steps[0])) > 1e-9 * steps[0]:
        raise ValueError(
            "simulate: a fixed-step solver needs uniformly spaced ts (its steps land on "
            f"them); steps range from {steps.min():.6g} to {steps.max():.6g} s"
        )


def _failure_message(ts, x, result, n_acc, max_steps) -> str:
    x = np.asarray(x)
    ts = np.asarray(ts)
    good = np.all(np.isfinite(x), axis=-1)
    reached = ts[np.argmin(good)] if not good.all() else ts[-1]
    steps = int(np.max(np.asarray(n_acc)))
    if steps == 0:
        why = "no step could be accepted: the vector field is not finite at the start"
        hint = "check the parameters (NaN, inf, zero masses) and the initial state"
    elif bool(np.any(np.asarray(result == diffrax.RESULTS.max_steps_reached))):
        why = f"the solver reached max_steps={max_steps} ({steps} accepted)"
        hint = "raise max_steps, loosen rtol/atol, or shorten the record"
    elif bool(np.all(np.asarray(result == diffrax.RESULTS.successful))):
        why = "the state became non-finite"
        hint = "check the parameters (NaN, inf or non-physical values)"
    else:
        why = "the step size collapsed or the solve stopped"
        hint = "check the parameters; the state is probably diverging"
    return (
        f"jaxhex.simulate failed: {why}; outputs are finite only before t = {reached:.6g} s "
        f"of [{ts[0]:.6g}, {ts[-1]:.6g}] s. Fix: {hint}."
    )
