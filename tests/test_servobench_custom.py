"""A user's controller in the servo benchmark: ``module:callable`` on the command line and on
worker processes, the errors of a bad spec, the Python route of docs/benchmark.md (its example
block run as it stands), and the suite's plant class (``SuitePlant``)."""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjmanip.servobench import CONTROLLERS, Episode, episodes_for, results_markdown, run_episode, run_suite
from mjmanip.servobench.controllers import ControllerSpecError, resolve_controller

ROOT = Path(__file__).resolve().parents[1]
MAKE, REFERENCE = "tests.custom_controller:make", "tests.custom_controller:reference"
NUMBERS = ("success_rate", "median_final_px", "median_final_mm", "median_overshoot_px", "peak_v")


@pytest.fixture
def from_root(monkeypatch):
    """Run from the repository root with ``tests.custom_controller`` importable (as ``python -m``
    from the root has it), ``sys.path`` restored afterwards."""
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(sys, "path", [str(ROOT), *sys.path])


def _cli(*args, cwd=ROOT):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the module imports from the cwd alone
    return subprocess.run([sys.executable, "-c", "from mjmanip.cli import main; raise SystemExit(main())", "bench",
                           "servo-suite", *args], capture_output=True, text=True, cwd=cwd, env=env)


def test_the_command_runs_a_module_controller_on_two_worker_processes(tmp_path):
    out = tmp_path / "suite"
    r = _cli("--controllers", f"{MAKE},{REFERENCE}", "--families", "pixel_noise", "--goals", "1", "--workers", "2",
             "--no-throughput", "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["controllers"] == [MAKE, REFERENCE] and "2 worker process(es)" in doc["meta"]["description"]
    for spec in (MAKE, REFERENCE):  # rows named by the spec (not by the policy's `name` attribute, "zero-volts")
        rows = [row for row in doc["rows"] if row["controller"] == spec]
        assert [row["level"] for row in rows] == ["none", "mild", "moderate", "severe"]
        assert all(isinstance(row[k], (int, float)) and math.isfinite(row[k]) for row in rows for k in NUMBERS)
        assert f"| {spec} | pixel_noise | none | 1 |" in r.stdout
    zero = [row for row in doc["rows"] if row["controller"] == MAKE]
    assert all(row["success_rate"] == 0.0 and row["peak_v"] == 0.0 and row["safe_stops"] == {"marker_lost": 1}
               for row in zero)
    ref = [row for row in doc["rows"] if row["controller"] == REFERENCE]
    assert all(row["success_rate"] == 1.0 and 0 < row["median_time_s"] < 5 for row in ref)
    assert "zero-volts" not in r.stdout


def test_a_name_that_is_not_a_controller_is_a_usage_error_through_mjmanip(tmp_path):
    r = _cli("--controllers", "zero-volts", "--families", "pixel_noise", "--goals", "1", "--no-throughput",
             "--out", str(tmp_path / "never"))
    assert r.returncode == 2, r.stderr
    assert ("unknown controller 'zero-volts': neither a built-in controller (thesis-multirate, thesis-continuous, "
            "ibvs-broyden, ibvs-rls, estimated-calibration, calibrated-oracle) nor module:callable") in r.stderr
    assert not (tmp_path / "never").exists()  # refused before anything ran


def _bad_module(folder: Path, name: str, source: str) -> str:
    (folder / f"{name}.py").write_text(source)
    return f"{name}:make"


@pytest.mark.parametrize("spec, message", [
    ("nosuch_controller_module:make", "controller 'nosuch_controller_module:make': no module named "
                                      "'nosuch_controller_module' (the module must be importable"),
    ("tests.nosuch:make", "no module named 'tests.nosuch'"),
    ("tests.custom_controller:nope", "controller 'tests.custom_controller:nope': module 'tests.custom_controller' "
                                     "has no attribute 'nope'"),
    ("tests.custom_controller:Factories.nope", "'tests.custom_controller.Factories' has no attribute 'nope'"),
    ("tests.custom_controller:NOT_CALLABLE", "controller 'tests.custom_controller:NOT_CALLABLE': "
                                             "tests.custom_controller.NOT_CALLABLE is not callable (type int)"),
    ("tests.custom_controller:", "controller 'tests.custom_controller:': expected module:callable"),
    ("my-module:make", "controller 'my-module:make': expected module:callable"),
    ("tests.custom_controller.make", "did you mean 'tests.custom_controller:make'?"),
    ("raises_on_import:make", "controller 'raises_on_import:make': importing module 'raises_on_import' failed: "
                              "RuntimeError: boom"),
    ("needs_missing_dep:make", "importing module 'needs_missing_dep' failed: ModuleNotFoundError: No module named "
                               "'nosuch_dependency_xyz'"),
    ("bad_syntax:make", "importing module 'bad_syntax' failed: SyntaxError"),
])
def test_a_bad_spec_exits_2_naming_it_before_any_episode(spec, message, tmp_path, from_root, capsys):
    from mjmanip.benchmarks.servo_suite import main

    _bad_module(tmp_path, "raises_on_import", 'raise RuntimeError("boom")\n')
    _bad_module(tmp_path, "needs_missing_dep", "import nosuch_dependency_xyz\n")
    _bad_module(tmp_path, "bad_syntax", "def make(ctx:\n")
    sys.path.insert(0, str(tmp_path))
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exit_:
        main(["--controllers", f"calibrated-oracle,{spec}", "--families", "pixel_noise", "--goals", "1",
              "--workers", "1", "--no-throughput", "--no-progress", "--out", str(out)])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_resolving_names_and_specs(from_root):
    import tests.custom_controller as mod

    assert all(resolve_controller(name) is CONTROLLERS[name] for name in CONTROLLERS)
    assert resolve_controller(MAKE) is mod.make
    assert resolve_controller("tests.custom_controller:Factories.zero") is mod.Factories.zero
    with pytest.raises(ControllerSpecError, match="a controller is named by a string"):
        resolve_controller(mod.make)
    assert issubclass(ControllerSpecError, ValueError)  # the command's usage-error path
    with pytest.raises(ValueError, match="unknown controller 'zero-volts'"):
        episodes_for(["zero-volts"], ["pixel_noise"], 1)


def test_a_factory_that_raises_is_a_safe_stop(from_root):
    r = run_episode(Episode("tests.custom_controller:broken", "none", "none", 0))
    assert not r["success"] and r["stop"] == "controller_error" and r["peak_v"] == 0.0
    assert r["error"] == "RuntimeError: this factory is broken" and math.isfinite(r["final_px"])


def test_a_spec_runs_on_a_process_pool_as_serially(from_root):
    from mjmanip.util.parallel import process_pool

    eps = episodes_for([MAKE], ["pixel_noise"], 1, time_limit_s=3.0)[::3]  # none, severe
    serial = run_suite(eps)
    with process_pool(2) as ex:
        pooled = run_suite(eps, ex)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "wall_s"} for r in rs]  # noqa: E731
    assert strip(serial) == strip(pooled) and [r["controller"] for r in pooled] == [MAKE, MAKE]


def test_results_markdown_takes_any_meta_a_user_has():
    rows = [{"controller": MAKE, "family": "pixel_noise", "level": "none", "episodes": 1, "success_rate": 0.0,
             "median_time_s": None, "p90_time_s": None, "median_final_px": 626.0, "median_final_mm": 317.0,
             "median_overshoot_px": 464.0, "peak_v": 0.0, "safe_stops": {"marker_lost": 1}}]
    line = f"| {MAKE} | pixel_noise | none | 1 | 0 % | — | — | 626 | 317 | 464 | 0 | marker_lost: 1 |"
    bare = results_markdown(rows)
    assert bare.splitlines()[0] == "# Servo benchmark" and line in bare
    assert results_markdown(rows, {}) == bare
    described = results_markdown(rows, {"description": "my run"}).splitlines()
    assert described[:3] == ["# Servo benchmark", "", "my run"]
    assert results_markdown(rows, {"title": "t"}).splitlines()[0] == "# Servo benchmark: t"


def _docs_example() -> str:
    text = (ROOT / "docs" / "benchmark.md").read_text()
    start = text.index("```python\n", text.index("tests/test_servobench_custom.py runs this")) + len("```python\n")
    return text[start:text.index("```", start)]


def test_the_python_example_of_the_docs_runs_as_it_stands():
    code = _docs_example()
    assert "register(" in code and "print(results_markdown(rows" in code
    stdout = io.StringIO()
    try:
        with contextlib.redirect_stdout(stdout):
            exec(compile(code, "docs/benchmark.md", "exec"), {"__name__": "docs_example"})  # noqa: S102
    finally:
        CONTROLLERS.pop("zero-volts", None)
    table = stdout.getvalue()
    assert table.startswith("# Servo benchmark: zero volts against the calibrated oracle")
    assert "| zero-volts | pixel_noise | none | 1 | 0 % |" in table
    assert "| calibrated-oracle | pixel_noise | severe | 1 | 100 % |" in table


def test_the_suite_plant_is_suite_plant_not_the_servo_plant():
    import mjmanip.servobench.plant as suite
    from mjmanip.servo.plant import Plant

    assert isinstance(suite.plant(), suite.SuitePlant) and not hasattr(suite, "Plant")
    assert suite.SuitePlant is not Plant and "SuitePlant" in suite.__all__
