"""Long runs lose nothing, the co-design's: `mjmanip bench codesign` killed with SIGKILL at a random
point, then interrupted with Ctrl-C, and resumed, ends with the results.json of an uninterrupted
run; a resume with other options is refused naming them."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Short settings: both optimisers, one seed, 4 × 2 surrogate evaluations, one validation run each.
BENCH = [sys.executable, "-m", "mjmanip.benchmarks.codesign", "--seeds", "1", "--population", "4", "--generations",
         "2", "--finalists", "1", "--sample", "0", "--workers", "1"]


def _default_sigint() -> None:
    """In the child: Ctrl-C as in a terminal (a background job starts with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _units(out: Path) -> int:
    """Finished units in the journal (a temporary file a kill left half-written is not one)."""
    units = out / "journal" / "units"
    return sum(1 for p in units.rglob("*") if p.is_file() and not p.name.startswith(".")) if units.is_dir() else 0


def _wait_for(proc: subprocess.Popen, out: Path, n: int, timeout: float = 300) -> None:
    """Until the run has recorded its options (killed before, there is no run to resume) and
    finished ``n`` units."""
    deadline = time.time() + timeout
    while time.time() < deadline and not (out / "journal" / "run.json").is_file() and proc.poll() is None:
        time.sleep(0.02)
    while time.time() < deadline and _units(out) < n and proc.poll() is None:
        time.sleep(0.05)


def _results(out: Path) -> str:
    """results.json without its wall times, as canonical text (NaN compares equal to NaN)."""
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k != "wall_s"}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    return json.dumps(strip(json.loads((out / "results.json").read_text())), sort_keys=True)


def test_a_codesign_benchmark_killed_at_a_random_point_resumes_to_the_same_results(tmp_path, capsys):
    full, cut = tmp_path / "full", tmp_path / "cut"
    done = subprocess.run([*BENCH, "--out", str(full)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    n = _units(full)  # 2 × (search.json, 2 generations, 1 validation run, the row) = 10
    seed = int(os.environ.get("LONG_RUNS_KILL_SEED") or random.randrange(10**6))
    rng = random.Random(seed)
    k, delay = rng.randint(0, n - 3), rng.uniform(0.0, 1.0)  # leaves work for the Ctrl-C below
    print(f"SIGKILL after {k} of {n} units + {delay:.2f} s (LONG_RUNS_KILL_SEED={seed} repeats it)")

    proc = subprocess.Popen([*BENCH, "--out", str(cut)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    _wait_for(proc, cut, k)
    time.sleep(delay)
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    kept = _units(cut)

    from mjmanip.benchmarks.codesign import main

    with pytest.raises(SystemExit) as refused:
        main(["--resume", str(cut), "--population", "5"])
    assert refused.value.code == 2 and "population: was 4, now 5" in capsys.readouterr().err

    # resumed, then Ctrl-C once it has finished one more unit: one message, the partial table, exit 130
    proc = subprocess.Popen([*BENCH[:3], "--resume", str(cut)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, preexec_fn=_default_sigint)
    _wait_for(proc, cut, kept + 1)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "leaked semaphore" not in err, err
    partial = json.loads((cut / "results.json").read_text())
    assert partial["partial"] is True
    assert f"codesign benchmark interrupted: {len(partial['rows'])} of 2 searches finished" in err
    assert f"resume with: mjmanip bench codesign --resume {cut}" in err

    res = subprocess.run([*BENCH[:3], "--resume", str(cut)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    assert _results(cut) == _results(full)


def test_the_pipelines_co_design_keeps_its_units_in_the_runs_journal(monkeypatch, tmp_path):
    """`mjmanip pipeline --co-design` hands its journal's folder to the search (whose resume the test
    above checks end to end through `bench codesign`)."""
    import mjmanip.codesign.run as co_run
    from mjmanip.design.case_studies import default_design
    from mjmanip.pipeline import run as pipeline_run

    seen = {}
    monkeypatch.setattr(co_run, "run_co_design", lambda *a, **kw: seen.update(kw) or "searched")
    config = pipeline_run.PipelineConfig(task="weld-line", quick=True, co_design=True, workers=1)
    units = tmp_path / "journal" / "units"
    assert pipeline_run._co_design(config, default_design(config.task), None, lambda text: None, units) == "searched"
    assert seen["journal"] == units / "codesign"
