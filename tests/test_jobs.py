"""ProgressJob: a computation in a child process, its progress and result over a pipe."""

from __future__ import annotations

import os
import threading

from app.jobs import ProgressJob


def counting(n: int, progress=None):
    for i in range(n):
        progress((i + 1) / n, f"step {i + 1}")
    return {"pid": os.getpid(), "n": n}


def failing(progress=None):
    from sim.errors import LogError

    raise LogError("bad.csv: missing column 'theta'")


def waiting_forever(progress=None):
    progress(0.1, "started")
    threading.Event().wait()


def dying(progress=None):
    os._exit(3)


class Recorder:
    def __init__(self) -> None:
        self.progress: list[tuple[float, str]] = []
        self.done: list = []
        self.errors: list[str] = []
        self.event = threading.Event()
        self.started = threading.Event()

    def on_progress(self, f: float, text: str) -> None:
        self.progress.append((f, text))
        self.started.set()

    def on_done(self, result) -> None:
        self.done.append(result)
        self.event.set()

    def on_error(self, message: str) -> None:
        self.errors.append(message)
        self.event.set()

    def job(self) -> ProgressJob:
        return ProgressJob(self.on_progress, self.on_done, self.on_error, name="test job")


def test_result_and_progress_come_back_from_another_process():
    rec = Recorder()
    job = rec.job()
    job.start(counting, 4)
    assert rec.event.wait(60)
    assert rec.done[0]["n"] == 4 and rec.done[0]["pid"] != os.getpid()
    assert [f for f, _ in rec.progress] == [0.25, 0.5, 0.75, 1.0]
    job.close()


def test_errors_are_one_line_messages():
    rec = Recorder()
    job = rec.job()
    job.start(failing)
    assert rec.event.wait(60)
    assert rec.errors == ["bad.csv: missing column 'theta'"] and not rec.done
    rec = Recorder()
    job = rec.job()
    job.start(dying)
    assert rec.event.wait(60)
    assert "ended unexpectedly (exit code 3)" in rec.errors[0]


def test_a_new_start_cancels_the_running_job():
    rec = Recorder()
    job = rec.job()
    job.start(waiting_forever)
    assert rec.started.wait(60)
    first = job._proc
    job.start(counting, 2)
    assert not first.is_alive()
    assert rec.event.wait(60)
    assert rec.done[0]["n"] == 2 and not rec.errors  # the cancelled one says nothing
    job.start(waiting_forever)
    job.close()
    assert not job.running
