"""The AO cast beside hierarchy, wind and bark (vegbake.aside, vegbake.run.bake_tree)."""

import hashlib
import json
import threading
from pathlib import Path

import pytest

import vegbake.run
from vegbake import aside
from vegbake.aside import OVERLAP_ENV, AsideContext, Cancelled, overlap_enabled
from vegbake.cli import main
from vegbake.errors import BakeError
from vegbake.examples import write_example
from vegbake.pipeline import Context


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    d = tmp_path_factory.mktemp("aside")
    write_example(d / "t.obj", "small", 0)
    return d / "t.obj"


def _build(src, out, capsys, *extra):
    with pytest.raises(SystemExit) as exc:
        main(["build", str(src), "-o", str(out), "--ao-rays", "16", "--leaf-size", "64", "--noise-size", "16",
              "--no-cache", "--json", *map(str, extra)])
    cap = capsys.readouterr()
    text = cap.out
    return exc.value.code, (json.loads(text[text.index("{"):]) if "{" in text else None), cap.out + cap.err


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def test_overlap_is_for_a_serial_cpu_build_on_several_cores(monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.delenv(OVERLAP_ENV, raising=False)
    assert overlap_enabled(True, "cpu", Context())
    assert not overlap_enabled(False, "cpu", Context())
    assert not overlap_enabled(True, "gpu", Context())
    assert not overlap_enabled(True, "cpu", Context(threads=1))  # a batch worker
    monkeypatch.setenv(OVERLAP_ENV, "0")
    assert not overlap_enabled(True, "cpu", Context())
    monkeypatch.delenv(OVERLAP_ENV)
    monkeypatch.setattr("os.cpu_count", lambda: 1)
    assert not overlap_enabled(True, "cpu", Context())


def test_the_ao_beside_the_other_stages_gives_the_serial_bytes_and_report(src, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    where = []
    ao_stage = vegbake.run.ao_stage

    def spy(tree, options, ctx):
        where.append(threading.current_thread().name)
        return ao_stage(tree, options, ctx)

    monkeypatch.setattr(vegbake.run, "ao_stage", spy)
    monkeypatch.setenv(OVERLAP_ENV, "0")
    code0, serial, _ = _build(src, tmp_path / "serial.glb", capsys)
    monkeypatch.setenv(OVERLAP_ENV, "1")
    code1, aside, _ = _build(src, tmp_path / "aside.glb", capsys)
    assert code0 == code1 == 0
    assert where[0] == threading.current_thread().name and where[1].startswith("vegbake-ao")
    assert _sha(tmp_path / "serial.glb") == _sha(tmp_path / "aside.glb")
    timing = ("max_rss_mib", "ao_rays_per_second", "ao_bounce_seconds", "cpu_seconds")
    assert {k: v for k, v in serial["counts"].items() if k not in timing} == \
        {k: v for k, v in aside["counts"].items() if k not in timing}
    assert list(serial["counts"]["max_rss_mib"]) == list(aside["counts"]["max_rss_mib"])  # stage order
    assert set(serial["counts"]["cpu_seconds"]) == set(aside["counts"]["cpu_seconds"]) == set(serial["times"])
    assert serial["warnings"] == aside["warnings"] and set(serial["times"]) == set(aside["times"])


def test_a_failing_stage_stops_the_ao_and_its_error_stands(src, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.delenv(OVERLAP_ENV, raising=False)
    started = threading.Event()
    ao_stage = vegbake.run.ao_stage

    def ao_spy(tree, options, ctx):
        started.set()
        return ao_stage(tree, options, ctx)

    def failing_wind(tree, options, ctx):
        assert started.wait(30)  # the AO is casting while this stage fails
        raise BakeError("wind failed on purpose", stage="wind")

    monkeypatch.setattr(vegbake.run, "ao_stage", ao_spy)
    monkeypatch.setattr(vegbake.run, "wind", failing_wind)
    code, _, err = _build(src, tmp_path / "x.glb", capsys, "--ao-rays", "4096")
    assert code != 0 and "wind failed on purpose" in err and "Traceback" not in err
    assert not (tmp_path / "x.glb").exists()
    assert not [t for t in threading.enumerate() if t.name.startswith("vegbake-ao")]  # stopped, not left


def test_an_ao_error_is_the_build_error(src, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.delenv(OVERLAP_ENV, raising=False)

    def bad_ao(tree, options, ctx):
        raise BakeError("AO failed on purpose", stage="ao")

    monkeypatch.setattr(vegbake.run, "ao_stage", bad_ao)
    code, _, err = _build(src, tmp_path / "y.glb", capsys)
    assert code != 0 and "AO failed on purpose" in err and "Traceback" not in err


def test_a_cancelled_side_bar_raises_and_records_replay_in_order():
    ctx = Context(verbosity=0)
    side = AsideContext(ctx)
    side.warn("ao", "first")
    side.log("ao", "hello", level=2)
    side.warn("ao", "second", 2)
    side.counts["max_rss_mib"] = {"ao": 1.0}
    side.times["ao"] = 0.5
    ctx.counts["max_rss_mib"] = {"wind": 2.0}
    bar = side.progress_bar("ao", 100, unit="ray")
    bar.update(10)
    side.cancel.set()
    with pytest.raises(Cancelled):
        bar.update(0)
    side.replay()
    assert list(ctx.warnings) == [("ao", "first"), ("ao", "second")] and ctx.warnings[("ao", "second")] == 2
    assert ctx.counts["max_rss_mib"] == {"wind": 2.0, "ao": 1.0} and ctx.times["ao"] == 0.5


@pytest.mark.parametrize("to", ["the process", "another thread"])
def test_an_interrupt_while_the_build_waits_for_the_ao_stops_it(src, tmp_path, capsys, monkeypatch, to):
    """A Ctrl-C reaches the process, and the kernel hands it to any one of its threads: sent to
    a thread other than the main one (the Timer's own), a main thread blocked in an untimed
    ``result()`` never saw it until the AO had cast to its end (it hung CI under load)."""
    import os
    import signal
    import time

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.delenv(OVERLAP_ENV, raising=False)
    finished = []
    ao_stage, bark_stage = vegbake.run.ao_stage, vegbake.run.bark_stage

    def ao_spy(tree, options, ctx):
        out = ao_stage(tree, options, ctx)
        finished.append(True)
        return out

    timers = []

    def bark_then_ctrl_c(tree, options, ctx):  # the main stages are done: the build now waits
        out = bark_stage(tree, options, ctx)
        if to == "the process":
            timers.append(threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)))
        else:
            timers.append(threading.Timer(0.5, lambda: signal.pthread_kill(threading.get_ident(), signal.SIGINT)))
        timers[-1].start()
        deadline.append(time.monotonic() + 20.0)
        return out

    # the AO holds at its first chunk until it is cancelled (20 s at most), so the signal comes
    # while the build waits for it however fast the machine: with a plain 4096-ray bake a quiet
    # machine had finished the whole build before the timer fired, and the late SIGINT then
    # interrupted the next test file's builds
    update = aside._DeferredBar.update
    deadline = []  # 20 s after the timer starts

    def held_update(self, n=1):
        self._cancel.wait(timeout=max(0.0, deadline[0] - time.monotonic()) if deadline else 30.0)
        return update(self, n)

    monkeypatch.setattr(aside._DeferredBar, "update", held_update)
    monkeypatch.setattr(vegbake.run, "ao_stage", ao_spy)
    monkeypatch.setattr(vegbake.run, "bark_stage", bark_then_ctrl_c)
    try:
        code, _, err = _build(src, tmp_path / "z.glb", capsys, "--ao-rays", "4096")
    finally:
        for t in timers:
            t.cancel()
            t.join()
    waited = time.monotonic() - (deadline[0] - 20.0)  # from the timer's start
    seen = f"exit {code}, AO cast to its end: {finished}, {waited:.1f} s after the timer, stderr: {err[-400:]!r}"
    assert code != 0 and "Traceback" not in err, seen
    assert finished == [], seen  # cancelled at a chunk, not cast to its end
    assert waited < 10.0, seen  # stopped within 10 s of the signal, not when the hold ran out
    assert not (tmp_path / "z.glb").exists()
    assert not [t for t in threading.enumerate() if t.name.startswith("vegbake-ao")]


def test_the_export_work_without_the_ao_is_done_while_it_casts(src, tmp_path, capsys, monkeypatch):
    """Beside the AO the main thread makes the tangents, the PNGs and the wind bound
    (vegbake/io/export_memo.py); the export then reuses them, and the bytes are the serial
    build's."""
    import vegbake.geometry.tangents
    import vegbake.io.gltf_accessors as acc

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    calls = []
    real = vegbake.geometry.tangents.vertex_tangents

    def counted(*args):
        calls.append("export" if kept else "beside the AO")
        return real(*args)

    monkeypatch.setattr(acc, "vertex_tangents", counted)
    ao_stage = vegbake.run.ao_stage
    gate = threading.Event()

    def slow_ao(tree, options, ctx):  # the AO outlasts the main stages, as on a real tree
        gate.wait(30)
        return ao_stage(tree, options, ctx)

    real_prepare = vegbake.run.prepare_export
    kept = []

    def prepare(tree, cache=None):
        memo = real_prepare(tree, cache)
        kept.append(len(memo))
        gate.set()
        return memo

    monkeypatch.setattr(vegbake.run, "ao_stage", slow_ao)
    monkeypatch.setattr(vegbake.run, "prepare_export", prepare)
    monkeypatch.setenv(OVERLAP_ENV, "1")
    code1, _, _ = _build(src, tmp_path / "aside.glb", capsys)
    assert code1 == 0 and kept and kept[0] >= 8  # tangents x2, PNGs, the wind bound
    assert calls == ["beside the AO"] * 2  # trunk and leaves, once each, none in the export
    gate.set()
    monkeypatch.setenv(OVERLAP_ENV, "0")
    calls.clear()
    code0, _, _ = _build(src, tmp_path / "serial.glb", capsys)
    assert code0 == 0 and calls == ["export"] * 2
    assert _sha(tmp_path / "serial.glb") == _sha(tmp_path / "aside.glb")
