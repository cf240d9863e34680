"""Tests of vegbake.progress: drawn on terminals only, quiet otherwise, live while work runs."""

import io
import threading
import time

import pytest

from vegbake import progress
from vegbake.pipeline import Context


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture(autouse=True)
def no_env(monkeypatch):
    monkeypatch.delenv("VEGBAKE_PROGRESS", raising=False)


def test_bar_on_terminal_shows_percent_count_and_eta():
    out = Terminal()
    with progress.Progress("ao", 200, unit="pt", stream=out) as bar:
        assert bar.active
        bar.update(50)
        time.sleep(0.25)  # past tqdm's minimum redraw interval
        bar.update(50)
    text = out.getvalue()
    assert "ao" in text and "50%" in text and "100/200" in text
    assert "<" in text  # elapsed<remaining


def test_quiet_when_not_a_terminal_or_disabled_or_forced_off(monkeypatch):
    pipe = io.StringIO()
    with progress.Progress("ao", 10, stream=pipe) as bar:
        bar.update(10)
    assert pipe.getvalue() == "" and not bar.active
    term = Terminal()
    with progress.Progress("ao", 10, stream=term, enabled=False) as bar:
        bar.update(10)
    assert term.getvalue() == ""
    monkeypatch.setenv("VEGBAKE_PROGRESS", "0")
    with progress.Progress("ao", 10, stream=term) as bar:
        bar.update(10)
    assert term.getvalue() == ""
    monkeypatch.setenv("VEGBAKE_PROGRESS", "1")
    assert progress.progress_enabled(io.StringIO())


def test_context_quiet_and_json_draw_nothing():
    for ctx in (Context(verbosity=0, stream=Terminal()), Context(progress=False, stream=Terminal())):
        with ctx.progress_bar("ao", 10) as bar:
            bar.update(10)
        ctx.step("ao", 5, 10)
        ctx.step("ao", 10, 10)
        assert ctx.stream.getvalue() == ""


def test_timer_redraws_while_a_step_runs(monkeypatch):
    monkeypatch.setattr(progress, "REFRESH_SECONDS", 0.05)
    out = Terminal()
    with progress.Progress("slow", 10, stream=out) as bar:
        bar.update(1)
        before = out.getvalue().count("\r")
        time.sleep(0.5)  # one long step: no update() calls
        after = out.getvalue().count("\r")
    assert after >= before + 3


def test_updates_from_threads_add_up_and_step_closes():
    bar = progress.Progress("t", 4000, stream=Terminal())
    threads = [threading.Thread(target=lambda: [bar.update(1) for _ in range(1000)]) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    bar.close()
    assert bar.done == 4000
    ctx = Context(stream=Terminal())
    ctx.step("x", 1, 6)
    time.sleep(0.25)  # past tqdm's minimum redraw interval
    ctx.step("x", 3, 6)
    assert "50%" in ctx.stream.getvalue()
    ctx.step("x", 6, 6)
    assert "x" not in ctx.__dict__["_bars"]



def test_ao_bake_draws_a_bar_on_a_terminal():
    from vegbake.bake import ao
    from vegbake.examples import generate

    ex = generate("small", seed=0)
    ctx = Context(stream=Terminal())
    ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=8), ctx)
    assert "ao:" in ctx.stream.getvalue() and "%|" in ctx.stream.getvalue()
