"""What ``pip install .`` (not editable) gives a user on a clean machine.

The wheel is built from this source tree and installed, with its dependencies at the versions of
the running environment, into a new virtual environment (no access to this one's packages).
From there, outside the repository: every module of the source tree imports from the installed
copy; the smallest run of every CLI command completes; and part of the test suite passes against
the installed package. The constraints files the suite is run with are checked against
``pyproject.toml`` here too (docs/testing.md).
"""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("lock", ROOT / "scripts" / "lock.py")
lock = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lock)

#: test files run against the installed wheel: every layer, none needing the oracles' packages
WHEEL_TESTS = ("test_dh.py", "test_robots.py", "test_ik.py", "test_checks.py", "test_bad_inputs.py", "test_cameras.py",
               "test_gl.py", "test_evonorm.py", "test_env_reach.py")
#: left out of the copy the wheel is built from
BUILD_PRODUCTS = (".git", ".venv", "build", "dist", "*.egg-info", "out", "__pycache__", ".pytest_cache")
#: asserted by the conftest of the copied tests: the package under test is the venv's
CONFTEST = '''
import sys
from pathlib import Path

import mjmanip


def pytest_configure(config):
    where = Path(mjmanip.__file__).resolve()
    assert where.is_relative_to(Path(sys.prefix).resolve()), f"mjmanip imported from {where}, not the wheel"
'''


def source_modules() -> list[str]:
    """Every module of the source tree by its installed name (``envs/`` is ``mjmanip.envs``)."""
    names = []
    for top, pkg in ((ROOT / "mjmanip", "mjmanip"), (ROOT / "envs", "mjmanip.envs")):
        for path in sorted(top.rglob("*.py")):
            parts = list(path.relative_to(top).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            if parts != ["__main__"]:  # runs the CLI on import (`python -m mjmanip`, exercised below)
                names.append(".".join([pkg, *parts]))
    return names


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """(python, bin folder, work folder outside the repository) of a new venv holding the wheel."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy without build products: a stale build/lib would hide a missing package
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*BUILD_PRODUCTS))
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp), str(src)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = tmp.glob("mjmanip-*.whl")
    subprocess.run([sys.executable, "-m", "venv", str(tmp / "venv")], check=True)
    python, bin_dir = tmp / "venv" / "bin" / "python", tmp / "venv" / "bin"
    constraints = tmp / "constraints.txt"  # the running environment's versions: the test is of the wheel
    constraints.write_text(lock.verified_text())
    inst = subprocess.run([str(python), "-m", "pip", "install", "-q", "-c", str(constraints), str(wheel), "pytest"],
                          capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-3000:]
    work = tmp / "work"
    work.mkdir()
    return python, bin_dir, work


def _run(venv, *cmd: str, timeout: float = 600) -> subprocess.CompletedProcess:
    python, bin_dir, work = venv
    exe = str(python) if cmd[0] == "python" else str(bin_dir / cmd[0])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([exe, *cmd[1:]], capture_output=True, text=True, cwd=work, env=env, timeout=timeout)


@pytest.mark.slow
def test_every_module_imports_from_the_wheel(venv):
    python, _, work = venv
    expected = source_modules()
    assert {"mjmanip.codesign", "mjmanip.servobench", "mjmanip.envs.visual_servo"} <= set(expected)
    code = ("import importlib, json, sys\n"
            "out = {n: importlib.import_module(n).__file__ for n in json.loads(sys.argv[1])}\n"
            "print(json.dumps(out))")
    r = _run(venv, "python", "-c", code, json.dumps(expected))
    assert r.returncode == 0, r.stderr[-3000:]
    site = Path(_run(venv, "python", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))").stdout.strip())
    files = json.loads(r.stdout)
    assert all(Path(f).resolve().is_relative_to(site.resolve()) for f in files.values()), files
    assert (site / "mjmanip" / "py.typed").is_file() and not (site / "envs").exists()
    r = _run(venv, "python", "-c", "import envs")
    assert r.returncode != 0 and "No module named 'envs'" in r.stderr


@pytest.mark.slow
def test_import_mjmanip_registers_the_environments_from_the_wheel(venv):
    code = ("import gymnasium as gym, mjmanip\n"
            "gym.register_envs(mjmanip)\n"
            "env = gym.make('mjmanip/VisualServo-v0', measurement='closed-form')\n"
            "obs, info = env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n"
            "env.close()\n"
            "print(gym.spec('mjmanip/Reach-v0').entry_point)")
    r = _run(venv, "python", "-c", code)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["mjmanip.envs.reach:ReachEnv"]


@pytest.mark.slow
def test_bench_lists_every_packaged_benchmark_from_the_wheel(venv):
    from mjmanip.cli.bench import available

    r = _run(venv, "mjmanip", "bench", "--list", "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads(r.stdout)["benchmarks"] == available()  # the same list as the source tree's
    assert {"servo-suite", "codesign", "all"} <= set(available())


@pytest.mark.slow
def test_the_smallest_run_of_every_cli_command_completes_from_the_wheel(venv):
    _, _, work = venv
    task = work / "task.toml"
    task.write_text("name = 'short'\nwaypoints = [[1.0, 0.5, 0.5], [1.0, 0.0, 0.5], [1.0, -0.5, 0.5]]\n"
                    "[design]\njoints = 'RRR'\n[design.bounds]\n'a?' = [0.2, 1.5]\n'alpha?' = [-3.1416, 3.1416]\n"
                    "'m?' = [0.5, 2.0]\n[design.pin]\nalpha1 = 1.5708\n")
    runs = {
        "model": ["mjmanip", "model", "crs_a465", "--out", "crs.xml"],
        "render": ["mjmanip", "render", "crs_a465", "--out", "render", "--no-video", "--resolution", "320x240",
                   "--no-progress"],
        "servo": ["mjmanip", "servo", "--test", "one", "--measurement", "closed-form", "--seconds", "0.5",
                  "--no-progress", "--out", "servo"],
        "design": ["mjmanip", "design", "--task", str(task), "--quick", "--fitness", "weighted", "--workers", "1",
                   "--no-render", "--no-progress", "--out", "design"],
        "pipeline": ["mjmanip", "pipeline", "--co-design", "--quick", "--population", "8", "--generations", "1",
                     "--co-population", "4", "--co-generations", "1", "--co-nested-budget", "1", "--nested-budget", "1",
                     "--robots", "designed",
                     "--measurement", "closed-form", "--time-limit", "4", "--no-video", "--no-progress", "--out", "co"],
        "servo-suite": ["mjmanip", "bench", "servo-suite", "--quick", "--extra", "--controllers", "thesis-multirate",
                        "--families", "pixel_noise", "--goals", "1", "--workers", "1", "--no-throughput",
                        "--no-progress", "--out", "suite"],
        "bench all": ["mjmanip", "bench", "all", "--quick", "--json", "rows.json", "--extra", "--only", "vision"],
        "python -m": ["python", "-m", "mjmanip", "--version"],
    }
    for what, cmd in runs.items():
        r = _run(venv, *cmd)
        assert r.returncode == 0 and "Traceback" not in r.stderr, f"{what}: {' '.join(cmd)}\n{r.stderr[-3000:]}"
    assert (work / "crs.xml").read_text().startswith("<mujoco")
    assert json.loads((work / "co" / "report.json").read_text())["co_design"]
    assert json.loads((work / "suite" / "results.json").read_text())["rows"]
    assert json.loads((work / "rows.json").read_text())["sections"] == ["vision"]


@pytest.mark.slow
def test_part_of_the_suite_passes_against_the_installed_wheel(venv):
    """pytest from outside the repository on copies of the test files; their conftest fails the
    run unless mjmanip is the venv's."""
    _, _, work = venv
    tests = work / "tests"
    tests.mkdir()
    for name in WHEEL_TESTS:
        shutil.copy(ROOT / "tests" / name, tests / name)
    (tests / "conftest.py").write_text(CONFTEST)
    r = _run(venv, "python", "-m", "pytest", "-q", "-p", "no:cacheprovider", "-c", str(ROOT / "pyproject.toml"),
             "--rootdir", str(work), str(tests), timeout=1200)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert " passed" in r.stdout.splitlines()[-1] and "error" not in r.stdout.splitlines()[-1]


# --------------------------------------------------------------------------------------------
# the constraints files (docs/testing.md)
# --------------------------------------------------------------------------------------------
def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            req = Requirement(line)
            (spec,) = req.specifier
            assert spec.operator == "==", line
            pins[canonicalize_name(req.name)] = spec.version
    return pins


def test_the_oldest_constraints_are_pyprojects_floors():
    assert (ROOT / "tests" / "constraints" / "oldest.txt").read_text() == lock.oldest_text(), (
        "tests/constraints/oldest.txt is stale: run `python scripts/lock.py oldest`")


def test_the_verified_constraints_satisfy_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _pins(ROOT / "tests" / "constraints" / "verified.txt")
    assert "mjmanip" not in pins
    for text in project["dependencies"] + project["optional-dependencies"]["test"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"verified.txt pins no {name} (pyproject: {text})"
        assert req.specifier.contains(pins[name]), f"verified.txt: {name}=={pins[name]} is outside {text!r}"


def test_ci_runs_the_readmes_test_command():
    """The README holds two set-up commands (the main job, the suite); .ci/run is the second."""
    readme = (ROOT / "README.md").read_text()
    commands = [line for line in readme.splitlines() if line.startswith("python3 -m venv .venv")]
    assert len(commands) == 2 and "-c tests/constraints/verified.txt" in commands[1]
    assert "constraints" not in commands[0]  # the main job installs unpinned
    assert (ROOT / ".ci" / "run").read_text().splitlines()[-1] == commands[1]
