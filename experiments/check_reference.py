"""Checks of the record generator's FE reference model: on its own, and once against jaxhex.

Usage: python -m experiments.check_reference [--skip-convergence] [--skip-jaxhex]
       [--skip-short-pulse]        (all of it: ≈ 2 min)
       python -m experiments.check_reference --robustness [r02,r21]   (part 5 only)

1. The FE chain alone: fixed–fixed frequencies against the continuum `iπ √(C/m_r)`, and
   the modal damping leaves the quasi-static stretch (interior on the end-node line)
   undamped. The whole reference without damping, thrown from the nominal pose with a
   large twist (rotations of 0.1 rad, where the exact rod kinematics matter), conserves
   its energy; with the hinges cut, the free platform (1.5 rad) conserves its angular
   momentum in base axes (this tests Euler's gyroscopic term and the quaternion).
2. Convergence of the reference (noise-free readings): elements 48 → 96 per rod, RK4
   step 5 µs → 2.5 µs, on `impulse_linear`, `decay_fuzzy` and the largest ensemble
   record `ensemble/e05`. The differences must be far below the reading resolution
   (0.05 µm).
3. A one-off sanity check against jaxhex (not a test, nothing is tuned to it): the same
   excitation through `jaxhex.simulate` with N = 8 modes and finite kinematics, sensor
   readings from its pose `X = (Δp, rotation vector)`; RMS difference / RMS of the
   reference, per sensor. Also shown: jaxhex's default (N = 4, linear kinematics).
4. Why the fuzzy records use 2 ms pulses: `decay_fuzzy` with a 0.5 ms pulse (400 µm)
   is not converged in the discretisation, neither the FE reference in `n_e` nor
   jaxhex in N (see `FUZZY_PULSE` in make_records.py).
5. `--robustness`: the robustness benchmark's discretisation (`robustness_records.py`:
   96 elements per rod, the RK4 step from `h·ω_max ≤ 2`) on records of its own robots:
   elements n_e → 2 n_e (each with its own step by the same rule) and the step halved, on
   the noise-free readings; the amplitude pilot (6 elements) against the record; and,
   as in 3., jaxhex on the record's own robot TOML (N = 8 finite; as stated, N = 4
   finite; N = 4 linear), which also checks that both read the harmonic and step tables
   alike.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from experiments import make_records as mr


def rms_rel(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((x - ref) ** 2, axis=0) / np.mean(ref**2, axis=0))


def fmt(values, scale=1.0, spec=".2e") -> str:
    return "  ".join(f"{v * scale:{spec}}" for v in values)


def check_chain(robot: mr.Robot) -> None:
    print("1. FE chain, rod 1, n_e =", mr.N_ELEMENTS)
    mass, stiff = mr.bar_chain(robot.rod_mass[0], robot.joint_mass[0], mr.N_ELEMENTS)
    damp, omega = mr.chain_modal_damping(mass, stiff, robot.modal_damping)
    exact = np.arange(1, 9) * np.pi / np.sqrt(robot.rod_mass[0])
    print("   fixed-fixed ω_i / continuum, i = 1…8:", fmt(omega[:8] / exact, spec=".5f"))
    line = np.arange(1, mr.N_ELEMENTS + 1) / mr.N_ELEMENTS  # quasi-static stretch
    print(f"   |D · line| / |D| = {np.linalg.norm(damp @ line) / np.linalg.norm(damp):.1e}")
    h = mr.SAMPLE / mr.SUBSTEPS
    w_max = np.sqrt(mr.FUZZY["C_a"] + mr.FUZZY["dC_a"]) * np.max(
        np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real)
    )
    print(f"   highest chain mode at C = C_a + dC_a: h·ω_max = {h * w_max:.2f} (RK4 bound 2.83)")


def throw(robot: mr.Robot, samples: int = 101) -> list[np.ndarray]:
    """The reference (linear rods) from the nominal pose with a large initial twist,
    no drive; states at `samples` samples (0.5 ms apart)."""
    ref = mr.Reference(robot, mr.LinearLaw(np.full(6, 1e6)))
    y0 = mr.State(
        jnp.zeros((6, ref.n_e)),
        jnp.zeros((6, ref.n_e)),
        jnp.zeros(3),
        jnp.array([0.16, -0.08, 0.12]),
        jnp.array([1.0, 0.0, 0.0, 0.0]),
        jnp.array([16.0, -12.0, 24.0]),
    )
    rest = mr.Drive.zero()
    windows = {k: jnp.asarray(v) for k, v in rest.step_windows(ref.step_size()).items()}
    ys = mr._integrate(
        ref.drive_params(rest),
        y0,
        windows,
        jnp.float64(ref.step_size()),
        jnp.asarray(mr.SUBSTEPS),
        n_samples=samples,
    )
    return [np.asarray(a) for a in ys]


def check_free_platform(robot: mr.Robot) -> None:
    free = dataclasses.replace(robot, hinge_stiffness=np.zeros(6), hinge_damping=np.zeros(6))
    _, _, pos, vel, quat, omega = throw(free)
    mom = np.array([np.asarray(mr.quat_matrix(q)) @ robot.inertia @ w for q, w in zip(quat, omega)])
    angle = 2 * np.arccos(np.clip(np.abs(quat[:, 0]), 0, 1))
    drift = np.max(np.linalg.norm(mom - mom[0], axis=1)) / np.linalg.norm(mom[0])
    print(
        f"   free platform (hinges cut), thrown: rotation up to {angle.max():.2f} rad, "
        f"max |ΔL|/|L| (base axes) over 50 ms = {drift:.1e}, |ω| changes by "
        f"{np.ptp(np.linalg.norm(omega, axis=1)) / np.linalg.norm(omega[0]):.1e} relative "
        "(Euler's gyroscopic term at work)"
    )


def check_energy(robot: mr.Robot) -> None:
    undamped = dataclasses.replace(
        robot,
        hinge_damping=np.zeros(6),
        drive_damping=np.zeros(6),
        modal_damping=np.zeros(1),
    )
    ys = throw(undamped)
    n_e, n = mr.N_ELEMENTS, ys[0].shape[0]
    mats = [mr.bar_chain(undamped.rod_mass[k], undamped.joint_mass[k], n_e) for k in range(6)]
    energy, angle = [], []
    for i in range(n):
        u, v, pos, vel, quat, omega = (a[i] for a in ys)
        rot = np.asarray(mr.quat_matrix(quat))
        rod = robot.pole + pos + robot.top @ rot.T - robot.base
        eta = np.linalg.norm(rod, axis=1) - robot.lengths
        e = 0.5 * robot.mass * vel @ vel + 0.5 * omega @ robot.inertia @ omega
        for k, (m, kk) in enumerate(mats):
            e += 0.5 * v[k] @ m @ v[k] + 0.5 * 1e6 * u[k] @ kk @ u[k]
            e += 0.5 * robot.hinge_stiffness[k] * (u[k, -1] - eta[k]) ** 2
        energy.append(e)
        angle.append(2 * np.arccos(min(1.0, abs(quat[0]) / np.linalg.norm(quat))))
    energy = np.array(energy)
    print(
        f"   undamped, thrown: rotation up to {max(angle):.3f} rad, energy {energy[0]:.3f} J, "
        f"max |ΔE|/E over 50 ms = {np.max(np.abs(energy - energy[0])) / energy[0]:.1e}"
    )


def clean_readings(spec, robot, n_e, substeps):
    res = mr.run_record(spec, robot, n_e, substeps)
    return res["clean"], res


def check_convergence(robot: mr.Robot, specs) -> None:
    print("2. convergence of the reference (noise-free readings, all sensors)")
    for spec in specs:
        base, res = clean_readings(spec, robot, mr.N_ELEMENTS, mr.SUBSTEPS)
        print(f"   {spec.name}: {res['wall']:.1f} s at n_e = {mr.N_ELEMENTS}, h = 5 µs")
        for label, n_e, sub in (
            ("n_e 48 → 96", 2 * mr.N_ELEMENTS, mr.SUBSTEPS),
            ("h 5 → 2.5 µs", mr.N_ELEMENTS, 2 * mr.SUBSTEPS),
        ):
            other, _ = clean_readings(spec, robot, n_e, sub)
            diff = np.max(np.abs(other - base))
            print(
                f"     {label:<13} max |Δs| = {diff * 1e9:8.4f} nm "
                f"({diff / mr.RESOLUTION:.1e} resolution), RMS rel per sensor: "
                f"{fmt(rms_rel(base, other))}"
            )


def jaxhex_readings(model, spec, sensors, ts):
    import jax.numpy as jnp

    import jaxhex

    exc = jaxhex.excitation_from_dicts(spec.excitation)
    start = time.perf_counter()
    traj = jaxhex.simulate(model, exc, jnp.asarray(ts), rtol=1e-10, atol=1e-14, max_steps=10**6)
    wall = time.perf_counter() - start
    x = np.asarray(traj.X)
    rot = np.array([mr.rotvec_matrix(v) for v in x[:, 3:]])
    return mr.sensor_readings(sensors, x[:, :3], rot), wall


def fuzzy_model():
    """jaxhex's model of the generator's `prototype_fuzzy.toml` (via a temporary file)."""
    import tempfile
    from pathlib import Path

    import jaxhex

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / mr.FUZZY_CONFIG
        path.write_text(mr.fuzzy_config_text(), encoding="utf-8")
        return jaxhex.load_config(path)


def check_jaxhex(robot: mr.Robot, specs) -> None:
    import jaxhex

    print("3. reference vs jaxhex.simulate, RMS(jaxhex − reference)/RMS(reference) per sensor")
    for spec in specs:
        ref, res = clean_readings(spec, robot, mr.N_ELEMENTS, mr.SUBSTEPS)
        model = fuzzy_model() if spec.fuzzy else jaxhex.load_config(mr.PROTOTYPE)
        rms = fmt(np.sqrt(np.mean(ref**2, 0)), 1e6, ".2f")
        print(f"   {spec.name} (RMS of the reference, µm: {rms})")
        for label, m in (
            ("N=8 finite", model.with_options(n_modes=8, kinematics="finite")),
            ("N=4 linear", model.with_options(n_modes=4, kinematics="linear")),
        ):
            s, wall = jaxhex_readings(m, spec, res["sensors"], res["ts"])
            print(f"     {label}: {fmt(rms_rel(s, ref))}   (jaxhex {wall:.1f} s)")


def check_short_fuzzy_pulse(robot: mr.Robot, spec) -> None:
    print("4. decay_fuzzy with a 0.5 ms, 400 µm pulse instead (RMS rel, all sensors)")
    short = dataclasses.replace(spec, excitation=[mr.impulse(1, 400e-6, duration=0.5e-3)])
    fe = {n: clean_readings(short, robot, n, mr.SUBSTEPS) for n in (48, 96)}
    print(f"   FE 48 vs 96: {fmt(rms_rel(fe[48][0], fe[96][0]))}")
    model = fuzzy_model()
    res = fe[96][1]
    for n in (4, 8, 16):
        m = model.with_options(n_modes=n, kinematics="finite")
        s, _ = jaxhex_readings(m, short, res["sensors"], res["ts"])
        print(
            f"   jaxhex N={n:<2} vs FE 48: {fmt(rms_rel(s, fe[48][0]))}   "
            f"vs FE 96: {fmt(rms_rel(s, fe[96][0]))}"
        )


def check_robustness(names: list[str]) -> None:
    import tempfile
    from pathlib import Path

    import jaxhex
    from experiments import robustness_records as rr

    print("5. robustness benchmark: convergence of its discretisation (noise-free readings)")
    with tempfile.TemporaryDirectory() as tmp:
        for i in rr.select_many(names):
            spec, robot = rr.build(i, Path(tmp))
            n_e = rr.N_ELEMENTS
            sub = rr.substeps_for(robot, spec.law, n_e)
            base, res = clean_readings(spec, robot, n_e, sub)
            law = ", ".join(
                f"{k} = {v:.3g}"
                for k, v in mr.truth_table(robot, spec.law).items()
                if k in ("C", "C_m", "C_a", "hinge_stiffness")
            )
            print(
                f"   {spec.name} ({law}): {res['wall']:.1f} s at n_e = {n_e}, {sub} steps per "
                f"sample, RMS reading {np.sqrt(np.mean(base**2)) * 1e6:.2f} µm"
            )
            runs = (
                (f"n_e {n_e} → {2 * n_e}", 2 * n_e, rr.substeps_for(robot, spec.law, 2 * n_e)),
                (f"steps {sub} → {2 * sub}", n_e, 2 * sub),
                (f"pilot n_e {rr.PILOT_ELEMENTS}", rr.PILOT_ELEMENTS, None),
            )
            for label, n, steps in runs:
                steps = steps or rr.substeps_for(robot, spec.law, n)
                other, _ = clean_readings(spec, robot, n, steps)
                diff = np.max(np.abs(other - base))
                print(
                    f"     {label:<17} max |Δs| = {diff * 1e9:9.4f} nm "
                    f"({diff / mr.RESOLUTION:.1e} resolution), RMS rel per sensor: "
                    f"{fmt(rms_rel(base, other))}"
                )
            model = jaxhex.load_config(spec.config)
            for label, m in (
                ("jaxhex N=8 finite", model.with_options(n_modes=8, kinematics="finite")),
                ("jaxhex as stated", model),
                ("jaxhex N=4 linear", model.with_options(n_modes=4, kinematics="linear")),
            ):
                s, wall = jaxhex_readings(m, spec, res["sensors"], res["ts"])
                print(
                    f"     {label:<17} max |Δs| = {np.max(np.abs(s - base)) * 1e9:9.4f} nm, "
                    f"RMS rel per sensor: {fmt(rms_rel(s, base))}  ({wall:.1f} s)"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--robustness",
        nargs="?",
        const="r02,r21",
        help="only part 5, on these benchmark records (default r02,r21)",
    )
    parser.add_argument("--skip-convergence", action="store_true")
    parser.add_argument("--skip-jaxhex", action="store_true")
    parser.add_argument("--skip-short-pulse", action="store_true")
    args = parser.parse_args()
    if args.robustness:
        check_robustness(args.robustness.split(","))
        return
    robot = mr.load_robot()
    specs = {s.name: s for s in mr.record_specs(mr.load_linear_c())}
    check_chain(robot)
    check_energy(robot)
    check_free_platform(robot)
    if not args.skip_convergence:
        check_convergence(
            robot, [specs["impulse_linear"], specs["decay_fuzzy"], specs["ensemble/e05"]]
        )
    if not args.skip_jaxhex:
        check_jaxhex(robot, [specs["impulse_linear"], specs["packet_linear"], specs["decay_fuzzy"]])
    if not args.skip_short_pulse:
        check_short_fuzzy_pulse(robot, specs["decay_fuzzy"])


if __name__ == "__main__":
    main()
