"""Per-session jobs (JobRunner): run in a child process, cancelled at once, stopped at their
limit."""

from __future__ import annotations

import threading
import time

import pytest

from app.jobs import JobCancelled, JobRunner, JobTimeout, simulate_job
from sim import load_preset, simulate


def spin(seconds: float) -> float:
    """Busy for ``seconds`` of CPU, as a heavy analysis would be."""
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass
    return seconds


def counted(n: int, progress) -> int:
    for i in range(n):
        progress((i + 1) / n, f"step {i + 1}")
    return n


@pytest.fixture
def runner():
    r = JobRunner("test", time_limit=30.0)
    yield r
    r.close()


def test_a_job_returns_what_the_same_call_returns_here(runner):
    config = load_preset("robopersia-2005", ["plant.model=exact"])
    there = runner.run(simulate_job, config)
    here = simulate(config)
    assert there.metrics["x"].overshoot_pct == here.metrics["x"].overshoot_pct
    assert (there.pose == here.pose).all()
    seen = []
    assert runner.run(counted, 4, progress=lambda f, t: seen.append((f, t))) == 4
    assert seen == [(0.25, "step 1"), (0.5, "step 2"), (0.75, "step 3"), (1.0, "step 4")]
    assert runner.started == 1  # the child is kept for the next job


def test_errors_come_back_as_themselves(runner):
    from sim.errors import BudgetError

    heavy = load_preset("robopersia-2005", ["step.duration=20", "controller.rate_hz=500",
                                            "plant.substeps=200"])
    with pytest.raises(BudgetError, match="integration steps"):
        runner.run(simulate_job, heavy)


def test_cancel_kills_the_running_job_at_once(runner):
    out: list = []
    t = threading.Thread(target=lambda: out.append(_catch(runner.run, spin, 60.0)))
    t.start()
    assert _wait(lambda: runner._busy is not None and runner._busy.is_alive(), 30)
    proc = runner._busy
    runner.cancel()
    t.join(10)
    assert not t.is_alive() and isinstance(out[0], JobCancelled)
    assert _wait(lambda: not proc.is_alive(), 5)
    assert runner.run(spin, 0.01) == 0.01  # a fresh child takes the next job


def test_a_newer_ticket_cancels_only_older_ones(runner):
    out: list = []
    t = threading.Thread(target=lambda: out.append(_catch(runner.run, spin, 60.0, ticket=5)))
    t.start()
    assert _wait(lambda: runner._ticket == 5, 30)
    runner.cancel(below=5)  # the running job is the newest: it goes on
    assert t.is_alive() and runner._busy.is_alive()
    runner.cancel(below=6)
    t.join(10)
    assert isinstance(out[0], JobCancelled)
    with pytest.raises(JobCancelled):
        runner.run(spin, 0.01, ticket=4)  # older than what was asked for since


def test_a_job_past_its_time_limit_is_stopped():
    r = JobRunner("slow", time_limit=1.0)
    try:
        with pytest.raises(JobTimeout, match="time limit of 1 s"):
            r.run(spin, 60.0)
        assert r.run(spin, 0.01) == 0.01
    finally:
        r.close()


def _catch(fn, *args, **kw):
    try:
        return fn(*args, **kw)
    except Exception as exc:  # returned for the test to look at
        return exc


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def spin_fit(seconds: float, progress) -> float:
    progress(0.0, "started")
    return spin(seconds)


def test_a_fit_past_its_time_limit_is_stopped_and_said():
    from app.jobs import ProgressJob

    errors: list[str] = []
    started = threading.Event()
    job = ProgressJob(lambda f, t: started.set(), lambda r: None, errors.append,
                      name="fit", time_limit=1.0)
    try:
        job.start(spin_fit, 60.0)
        assert started.wait(30)
        assert _wait(lambda: bool(errors), 30)
        assert "time limit of 1 s" in errors[0]
        assert _wait(lambda: not job.running, 5)
    finally:
        job.close()
