"""The package as a user gets it: build the wheel, install it into a fresh virtual
environment (the locked versions as constraints, nothing from this checkout), and run
the README's main job from a directory outside the repository."""

import json
import os
import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _example_files() -> set[str]:
    """The data files the package names (`jaxhex.example_names()`: configurations,
    records and their sidecars), relative to `data/`."""
    import jaxhex

    names = jaxhex.example_names()
    paths = [jaxhex.example_config(n) for n in names["configs"]]
    for name in names["records"]:
        csv = jaxhex.example_record(name)
        paths += [csv, csv.with_suffix(".toml")]
    return {p.relative_to(jaxhex.data_dir()).as_posix() for p in paths}


def _run(cmd, cwd, env, timeout=900):
    result = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, (
        f"{' '.join(map(str, cmd))} exited {result.returncode}\n"
        f"stdout:\n{result.stdout[-4000:]}\nstderr:\n{result.stderr[-4000:]}"
    )
    return result


@pytest.mark.slow
def test_wheel_installs_and_runs_the_main_job(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    dist, venv, work = tmp_path / "dist", tmp_path / "venv", tmp_path / "work"
    work.mkdir()
    t0 = time.perf_counter()
    _run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", dist, ROOT],
        cwd=tmp_path,
        env=env,
    )
    (wheel,) = dist.glob("jaxhex-*.whl")
    # Its data: what the package uses at run time, no benchmark records.
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    data = {n.removeprefix("jaxhex/data/") for n in names if n.startswith("jaxhex/data/")}
    assert data == _example_files()
    print(f"\nwheel: {wheel.stat().st_size / 1e3:.0f} kB, {len(names)} files")
    _run([sys.executable, "-m", "venv", venv], cwd=tmp_path, env=env)
    python, jaxhex_cmd = venv / "bin" / "python", venv / "bin" / "jaxhex"
    _run(
        [python, "-m", "pip", "install", "--quiet", "-c", ROOT / "requirements.lock", wheel],
        cwd=work,
        env=env,
    )
    t_install = time.perf_counter() - t0

    # The installed package, not this checkout; its example data inside it.
    probe = _run(
        [
            python,
            "-c",
            "import jaxhex; print(jaxhex.__file__); print(jaxhex.__version__); "
            "print(jaxhex.example_record('impulse_linear')); "
            "print(jaxhex.load_config(jaxhex.example_config('octahedron')).variant.name)",
        ],
        cwd=work,
        env=env,
    ).stdout.split()
    assert Path(probe[0]).is_relative_to(venv) and probe[1] != "0+unknown"
    record = Path(probe[2])
    assert record.is_relative_to(venv) and record.with_suffix(".toml").is_file()
    assert probe[3] == "consistent"

    t_version = time.perf_counter()
    version = _run([jaxhex_cmd, "--version"], cwd=work, env=env).stdout.strip()
    t_version = time.perf_counter() - t_version
    assert version == f"jaxhex {probe[1]}"
    print(f"\njaxhex --version from the fresh install: {t_version:.2f} s")

    # The README's Python example as written, by the installed package, outside the
    # repository (a block that needed the checkout would fail here).
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    example = re.findall(r"```python\n(.*?)```", readme, flags=re.S)[0]
    (work / "readme_example.py").write_text(example, encoding="utf-8")
    shown = _run([python, "readme_example.py"], cwd=work, env=env).stdout.splitlines()
    assert shown[0] == "(101, 6)" and len(shown) >= 2, shown
    t1 = time.perf_counter()
    job = _run(
        [
            jaxhex_cmd,
            "identify",
            "jaxhex:impulse_linear",
            "--free",
            "C,c_h",
            "--start",
            "C=1.3e6,c_h=2.2e6",
            "--out",
            "out/identify.json",
            "--plot",
            "out/identify.png",
            "--save-config",
            "out/fitted.toml",
        ],
        cwd=work,
        env=env,
    )
    t_job = time.perf_counter() - t1
    report = json.loads((work / "out" / "identify.json").read_text())
    errors = {k: v["relative_error"] for k, v in report["parameters"].items()}
    print(
        f"\nwheel build + fresh install {t_install:.0f} s; main job {t_job:.0f} s; "
        f"relative errors {errors}"
    )
    assert set(errors) == {"C", "c_h"}
    assert all(abs(e) < 0.01 for e in errors.values())
    assert all(v["truth_in_interval"] for v in report["parameters"].values())
    assert (work / "out" / "identify.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "N/m" in job.stdout and "95 % interval" in job.stdout
    modes = _run([jaxhex_cmd, "modes", "out/fitted.toml", "--max", "6"], cwd=work, env=env)
    assert len(modes.stdout.splitlines()) == 7 and "f_n (Hz)" in modes.stdout
