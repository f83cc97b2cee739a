"""Long runs lose nothing: finished units are journalled atomically, a resumed run ends with the
same results as an uninterrupted one, a dead worker's unit is retried then recorded as failed,
Ctrl-C and SIGTERM end a run with its partial table and the resume command, and an output folder
that cannot be written is refused before the run starts."""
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

from mjmanip.util.files import check_output_dir
from mjmanip.util.journal import RunJournal
from mjmanip.util.jsonio import read_json, write_json
from mjmanip.util.parallel import process_pool, run_units

ROOT = Path(__file__).resolve().parents[1]
SUITE = ["--controllers", "thesis-multirate", "--families", "pixel_noise", "--goals", "1", "--no-throughput",
         "--no-progress", "--workers", "2"]


def test_the_journal_keeps_units_and_refuses_a_resume_with_other_options(tmp_path):
    j = RunJournal.start(tmp_path, {"goals": 3, "families": ["latency"]})
    j.record("000001", {"x": float("nan"), "ok": True})
    assert RunJournal.start(tmp_path, {"goals": 3, "families": ["latency"]}, resume=True).finished() == \
        {"000001": {"x": pytest.approx(float("nan"), nan_ok=True), "ok": True}}
    with pytest.raises(ValueError, match=r"--resume .*: the run there was started with other options: goals: was 3, "
                                         r"now 5"):
        RunJournal.start(tmp_path, {"goals": 5, "families": ["latency"]}, resume=True)
    assert RunJournal.start(tmp_path, {"goals": 5}).finished() == {}  # a new run clears the old journal
    with pytest.raises(ValueError, match="no interrupted run there"):
        RunJournal.start(tmp_path / "elsewhere", {}, resume=True)
    with pytest.raises(ValueError, match="plain file name"):
        j.record("../x", 1)


def test_a_file_is_replaced_whole_and_keeps_the_usual_mode(tmp_path):
    p = write_json(tmp_path / "r.json", {"a": [1, 2]})
    assert read_json(p) == {"a": [1, 2]} and not list(tmp_path.glob(".*tmp"))
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask


def test_an_output_folder_that_cannot_be_written_is_refused_before_the_run(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(ValueError, match=r"--out .*a-file/run: cannot write there"):
        check_output_dir(blocker / "run")
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(100, 100, 10 * 2**20))
    with pytest.raises(ValueError, match=r"only 10.0 MiB free on its disk; a run needs at least 50 MiB"):
        check_output_dir(tmp_path / "full")


def test_a_dead_workers_unit_is_retried_once_then_recorded_as_failed(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tests"))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")]))
    from long_run_units import square_or_die

    seen = []
    pool = process_pool(2)
    try:
        out = run_units(square_or_die, [(x, str(tmp_path)) for x in range(7)], executor=pool,
                        new_executor=lambda: process_pool(2), on_result=lambda i, r: seen.append(i),
                        on_failure=lambda item, exc: f"failed: {exc}")
    finally:
        pool.shutdown()
    assert out == [0, 1, 4, 9, 16, "failed: a worker process died twice running unit 5", 36]  # 3 died once: retried
    assert sorted(seen) == list(range(7))
    done = {0: "kept", 1: "kept"}  # a resumed run: finished units are not run again
    assert run_units(lambda x: x[0], [(x, "") for x in range(3)], done=done) == ["kept", "kept", 2]


def _default_sigint() -> None:
    """In the child: Ctrl-C as in a terminal (a shell starts a background job with SIGINT ignored,
    and Python then never turns it into KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _suite(out: Path, *extra: str, wait: bool = True):
    cmd = [sys.executable, "-m", "mjmanip.benchmarks.servo_suite", *SUITE, "--out", str(out), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            preexec_fn=_default_sigint)
    return proc.communicate(timeout=600) + (proc.returncode,) if wait else proc


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("full")
    _, err, rc = _suite(out)
    assert rc == 0, err
    return json.loads((out / "results.json").read_text())


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_suite_keeps_what_finished_and_resumes_to_the_same_results(tmp_path, uninterrupted, sig,
                                                                                  status):
    proc = _suite(tmp_path / "cut", wait=False)
    units = tmp_path / "cut" / "journal" / "units"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(units.glob("*.json"))) < 1:
        time.sleep(0.2)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert "Traceback" not in err and "leaked semaphore" not in err, err
    kept = len(list(units.glob("*.json")))
    assert f"servo suite interrupted: {kept} of 4 episodes finished" in err
    assert f"resume with: mjmanip bench servo-suite --resume {tmp_path / 'cut'}" in err
    assert read_json(tmp_path / "cut" / "results.json")["partial"] is True
    # its workers are gone
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path / "cut") not in ps
    # resumed (the options come from the journal; one that changes the results is refused)
    _, err2, rc2 = _suite(tmp_path / "cut", "--resume", str(tmp_path / "cut"), "--goals", "2")
    assert rc2 == 2 and "goals: was 1, now 2" in err2
    cmd = [sys.executable, "-m", "mjmanip.benchmarks.servo_suite", "--resume", str(tmp_path / "cut"), "--no-progress"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    a, b = uninterrupted, json.loads((tmp_path / "cut" / "results.json").read_text())
    assert a["rows"] == b["rows"]
    assert [{k: v for k, v in e.items() if k != "wall_s"} for e in a["episodes"]] == \
        [{k: v for k, v in e.items() if k != "wall_s"} for e in b["episodes"]]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


def test_a_suite_killed_at_a_random_point_resumes_to_the_same_results_and_leaves_no_worker(tmp_path, uninterrupted):
    seed = int(os.environ.get("LONG_RUNS_KILL_SEED") or random.randrange(10**6))
    rng = random.Random(seed)
    k, delay = rng.randint(0, 3), rng.uniform(0.0, 1.0)
    print(f"SIGKILL after {k} of 4 episodes + {delay:.2f} s (LONG_RUNS_KILL_SEED={seed} repeats it)")
    cut = tmp_path / "cut"
    proc = _suite(cut, wait=False)
    units = cut / "journal" / "units"
    deadline = time.time() + 300
    # from when the run has recorded its options (killed before, there is no run to resume)
    while time.time() < deadline and not (cut / "journal" / "run.json").is_file() and proc.poll() is None:
        time.sleep(0.02)
    while time.time() < deadline and len(list(units.glob("*.json"))) < k and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(delay)
    children = [int(p) for p in subprocess.run(["ps", "-o", "pid=", "--ppid", str(proc.pid)], capture_output=True,
                                               text=True).stdout.split()]
    proc.kill()
    proc.communicate(timeout=60)
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(p) for p in children):
        time.sleep(0.1)
    assert not [p for p in children if _alive(p)], "a worker outlived its killed parent"
    cmd = [sys.executable, "-m", "mjmanip.benchmarks.servo_suite", "--resume", str(cut), "--no-progress"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    a, b = uninterrupted, json.loads((cut / "results.json").read_text())
    assert a["rows"] == b["rows"]
    assert [{k: v for k, v in e.items() if k != "wall_s"} for e in a["episodes"]] == \
        [{k: v for k, v in e.items() if k != "wall_s"} for e in b["episodes"]]


@pytest.mark.parametrize("command", ["pipeline", "design", "servo", "render", "demo"])
def test_every_long_command_refuses_an_output_folder_it_cannot_write(tmp_path, command, capsys):
    from mjmanip.cli import main

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    argv = {"pipeline": ["pipeline"], "design": ["design", "--case", "tube-weld"], "servo": ["servo"],
            "render": ["render", "crs_a465"], "demo": ["demo"]}[command]
    assert main([*argv, "--out", str(blocker / "out")]) == 2
    assert "cannot write there" in capsys.readouterr().err


def test_a_design_resumed_from_its_checkpoint_ends_where_an_uninterrupted_one_does(tmp_path):
    import numpy as np

    from mjmanip import design as D
    from mjmanip.model import robots, tasks

    space = D.DesignSpace(robots.angular3(), {"a2": (1.0, 4.0), "a3": (1.0, 4.0), "m2": (0.5, 5.0)})
    problem = D.DesignProblem(space, tasks.WELD_LINE, n_starts=4)
    kw = dict(fitness="weighted", pop_size=12, generations=6, seed=3, x0=robots.angular3())
    whole = D.design(problem, **kw)
    ck = tmp_path / "design.pkl"
    cut = D.design(problem, **kw, checkpoint=ck, callback=lambda es, ev, best: es.generation == 3)  # "interrupted"
    assert cut.stop_reason == "callback" and cut.nit == 3 and ck.is_file()
    resumed = D.design(problem, **kw, checkpoint=ck)
    assert resumed.nit == whole.nit and resumed.nfev == whole.nfev
    np.testing.assert_array_equal(resumed.x, whole.x)
    assert resumed.fun == whole.fun
    np.testing.assert_array_equal(resumed.history.best_f, whole.history.best_f)
    np.testing.assert_array_equal(resumed.archive_x, whole.archive_x)
    with pytest.raises(ValueError, match="written by a design of another problem or settings \\(different: run\\)"):
        D.design(problem, **(kw | {"seed": 4}), checkpoint=ck)


def _run_then_interrupt(command: str, base: list[str], tmp_path: Path, unit_glob: str) -> None:
    """Run ``base`` to its end in tmp_path/full, then again in tmp_path/cut with Ctrl-C as soon as a
    journal unit ``unit_glob`` is written: it must exit 130, without a traceback, naming the resume
    command (skipped if the run ended before the signal arrived: nothing to resume)."""
    full = subprocess.run([*base, "--out", str(tmp_path / "full")], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)
    assert full.returncode == 0, full.stderr
    proc = subprocess.Popen([*base, "--out", str(tmp_path / "cut")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, preexec_fn=_default_sigint)
    units = tmp_path / "cut" / "journal" / "units"
    deadline = time.time() + 300
    while time.time() < deadline and not list(units.glob(unit_glob)) and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip(f"the {command} finished before it could be interrupted")
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert f"resume with: mjmanip {command} --resume {tmp_path / 'cut'}" in err


def test_an_interrupted_design_command_resumes_to_the_same_results(tmp_path):
    task = str(ROOT / "assets" / "examples" / "position_task.toml")
    base = [sys.executable, "-m", "mjmanip", "design", "--task", task, "--quick", "--no-render", "--no-progress",
            "--workers", "1"]
    _run_then_interrupt("design", base, tmp_path, "*.pkl")
    refused = subprocess.run([sys.executable, "-m", "mjmanip", "design", "--resume", str(tmp_path / "cut"), "--seed",
                              "7"], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert refused.returncode == 2 and "seed: was '0', now '7'" in refused.stderr, refused.stderr
    res = subprocess.run([sys.executable, "-m", "mjmanip", "design", "--resume", str(tmp_path / "cut")],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    a, b = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("full", "cut"))
    for doc in (a, b):  # everything but wall times
        doc.pop("seconds")
        for r in doc["robots"]:
            r.pop("seconds", None)
    assert a == b


def _no_wall_times(x):
    if isinstance(x, dict):
        return {k: _no_wall_times(v) for k, v in x.items() if "wall" not in k and k != "seconds"}
    if isinstance(x, list):
        return [_no_wall_times(v) for v in x]
    return x


def test_an_interrupted_pipeline_resumes_to_the_same_report(tmp_path):
    task = str(ROOT / "assets" / "examples" / "position_task.toml")
    base = [sys.executable, "-m", "mjmanip", "pipeline", "--task", task, "--quick", "--measurement", "closed-form",
            "--no-video", "--no-progress"]
    _run_then_interrupt("pipeline", base, tmp_path, "servo_*.pkl")
    res = subprocess.run([sys.executable, "-m", "mjmanip", "pipeline", "--resume", str(tmp_path / "cut")],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "servo run kept from the interrupted run" in res.stdout
    a, b = (json.loads((tmp_path / d / "report.json").read_text()) for d in ("full", "cut"))
    assert _no_wall_times(a) == _no_wall_times(b)


def test_a_dask_worker_killed_mid_unit_has_its_unit_run_again_and_the_run_completes(tmp_path):
    """A LocalCluster of worker processes; the worker running unit 2 is killed (SIGKILL) while it
    runs it: the scheduler runs the unit again on a worker (the nanny restarts the dead one) and
    its result comes back. Unit 5 kills every worker that runs it: once the scheduler gives up on
    it (KilledWorker, after ``allowed-failures`` lost workers) it is recorded as failed with the
    reason, and the run completes."""
    distributed = pytest.importorskip("distributed")
    started = tmp_path / "unit-2-pid"

    def unit(x):  # pickled by value (a closure): the workers need not import this module
        import os
        import time

        if x == 2 and not os.path.exists(started):  # the first time: wait here to be killed
            with open(f"{started}.tmp", "w") as f:
                f.write(str(os.getpid()))
            os.replace(f"{started}.tmp", started)
            time.sleep(120)
        if x == 5:
            import signal

            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(0.05)
        return x * x

    killed = []

    def kill_when_started():
        deadline = time.time() + 120
        while not started.exists() and time.time() < deadline:
            time.sleep(0.02)
        pid = int(started.read_text())
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    import threading

    import dask

    failed = []
    cluster_kw = dict(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(**cluster_kw) as cluster, distributed.Client(cluster) as client:
        killer = threading.Thread(target=kill_when_started, daemon=True)
        killer.start()
        out = run_units(unit, list(range(6)), executor=client.get_executor(retries=1),
                        on_failure=lambda item, exc: failed.append((item, exc)) or f"failed: {type(exc).__name__}")
        killer.join(10)
        alive = list(client.scheduler_info()["workers"].values())
    assert killed and out == [0, 1, 4, 9, 16, "failed: KilledWorker"]
    assert [item for item, _ in failed] == [5] and "worker" in str(failed[0][1]).lower()
    assert killed[0] not in [w.get("pid") for w in alive]  # that worker is gone (the nanny started another)
