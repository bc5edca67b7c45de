"""A quiet library: every public function or class that can report progress is silent
unless asked (`progress=True`); the command line asks."""

import inspect

import jaxhex


def _callables():
    for name in dir(jaxhex):
        obj = getattr(jaxhex, name)
        if name.startswith("_") or not callable(obj):
            continue
        try:
            yield name, inspect.signature(obj)
        except (TypeError, ValueError):
            continue


def test_progress_is_off_by_default_everywhere():
    found, loud = [], []
    for name, sig in _callables():
        for key in ("progress", "progress_meter"):
            if key in sig.parameters:
                found.append(name)
                default = sig.parameters[key].default
                if default not in (False, None):
                    loud.append(f"{name}({key}={default!r})")
    # The functions that can report (so the test checks something).
    assert {"identify", "rodtest", "identify_ensemble", "evaluate_members"} <= set(found)
    assert {"design_experiment", "optimise_design", "check_design", "simulate"} <= set(found)
    assert not loud, f"loud by default: {loud}"


def test_the_command_line_asks_for_progress():
    """Each command module passes `progress=True` to the library calls that report."""
    from pathlib import Path

    root = Path(jaxhex.__file__).parent / "_cli"
    text = {p.name: p.read_text(encoding="utf-8") for p in root.glob("*.py")}
    assert text["_identify_command.py"].count("progress=True") == 2  # identify, --each
    assert text["_rod_commands.py"].count("progress=True") == 2  # rodtest, design
    assert "progress=True" in text["_commands.py"]  # sweep
