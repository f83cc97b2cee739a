"""What ``pip install .`` (not editable) puts on a machine: ``mjmanip`` with ``mjmanip.envs``, no
top-level ``envs``; the environments registered on ``import mjmanip``; the benchmarks inside the
package. The wheel is built from this source tree and installed into a temporary folder, and every
check runs in a fresh interpreter outside the repository."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp), str(ROOT)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    wheels = list(tmp.glob("mjmanip-*.whl"))
    assert len(wheels) == 1, wheels
    site = tmp / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                           str(wheels[0])], capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-2000:]
    return site


def _python(site: Path, code: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    cmd = [sys.executable, *(["-c", code] if code else []), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=site.parent, env=env)


@pytest.mark.slow
def test_the_wheel_has_mjmanip_envs_and_no_top_level_envs(installed):
    assert (installed / "mjmanip" / "envs" / "visual_servo.py").is_file()
    assert not (installed / "envs").exists()
    r = _python(installed, "import envs")
    assert r.returncode != 0 and "No module named 'envs'" in r.stderr


@pytest.mark.slow
def test_import_mjmanip_registers_the_environments_from_the_wheel(installed):
    code = ("import gymnasium as gym, mjmanip\n"
            "gym.register_envs(mjmanip)\n"
            "env = gym.make('mjmanip/VisualServo-v0', measurement='projection')\n"
            "obs, info = env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n"
            "env.close()\n"
            "print(mjmanip.__file__)\n"
            "print(gym.spec('mjmanip/Reach-v0').entry_point)")
    r = _python(installed, code)
    assert r.returncode == 0, r.stderr[-2000:]
    where, entry = r.stdout.split()
    assert Path(where).is_relative_to(installed)
    assert entry == "mjmanip.envs.reach:ReachEnv"


@pytest.mark.slow
def test_bench_lists_the_packaged_benchmarks_from_the_wheel(installed):
    r = _python(installed, "", "-m", "mjmanip", "bench", "--list")
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("design", "env", "evonorm", "ik", "model", "vision"):
        assert f"{name}: python -m mjmanip.benchmarks.{name}" in r.stdout
