"""The command line: build, inspect, errors as one line with exit code 2 and no output."""

import json
import subprocess
import sys

import pytest

from vegbake.cli import main
from vegbake.examples import write_example


def run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    obj, truth = write_example(d / "tree.obj", "small", 0)
    return obj


def test_build_json_report_and_inspect(small, tmp_path, capsys):
    out = tmp_path / "t.glb"
    code, so, se = run(["build", str(small), "-o", str(out), "--json", "--leaf-size", "64",
                        "--ao-rays", "8"], capsys)
    assert code == 0, se
    rep = json.loads(so)
    assert rep["output"] == str(out) and out.is_file()
    assert rep["counts"]["branches"] == 32 and rep["counts"]["levels"] == 3
    assert set(rep["times"]) >= {"load", "hierarchy", "wind", "leaf", "ao", "export"}
    assert rep["files"][str(out)] == out.stat().st_size
    code, so, se = run(["inspect", str(out), "--json"], capsys)
    assert code == 0
    info = json.loads(so)
    assert info["wind"]["branches"] == 32 and info["wind"]["levels"] == 3
    names = {p["material"]: p for p in info["primitives"]}
    assert "_VEGBAKE_WIND_WEIGHTS" in names["bark"]["attributes"]
    assert "_VEGBAKE_LEAF_PIVOT" in names["leaves"]["attributes"]
    assert info["leafTranslucency"] is True
    code, so, _ = run(["inspect", str(out)], capsys)
    assert code == 0 and "per level [1, 6, 25]" in so


def test_quiet_prints_nothing_and_defaults_output_beside_input(small, tmp_path, capsys):
    obj = tmp_path / "q.obj"
    obj.write_bytes(small.read_bytes())
    code, so, se = run(["build", str(obj), "-q", "--no-ao", "--no-translucency"], capsys)
    assert code == 0 and so == "" and se == ""
    assert (tmp_path / "q.glb").is_file()


@pytest.mark.parametrize("name,content", [
    ("missing.obj", None),
    ("bad.obj", b"\x00\xff" * 100),
    ("x.stl", b"solid x"),
    ("empty.obj", b"# nothing\n"),
    ("nan.obj", b"o Trunk\nv 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    ("range.obj", b"o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
])
def test_bad_input_one_line_exit_2_no_output(tmp_path, capsys, name, content):
    src = tmp_path / name
    if content is not None:
        src.write_bytes(content)
    needle = name
    out = tmp_path / "out.glb"
    code, so, se = run(["build", str(src), "-o", str(out)], capsys)
    assert code == 2
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in se
    assert not out.exists()
    assert list(tmp_path.glob("*.tmp")) == [] and list(tmp_path.glob(".*.tmp")) == []


def test_no_trunk_lists_objects(tmp_path, capsys):
    f = tmp_path / "t.obj"
    f.write_text("o Foo\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no Leaves\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\n")
    code, _, se = run(["build", str(f), "--trunk", "Bark"], capsys)
    assert code == 2 and "Foo" in se and "Leaves" in se


def test_bad_config_and_options(small, tmp_path, capsys):
    cfg = tmp_path / "w.toml"
    cfg.write_text("[wind]\nstrength = 'strong'\n")
    out = tmp_path / "o.glb"
    code, _, se = run(["build", str(small), "-o", str(out), "--config", str(cfg)], capsys)
    assert code == 2 and "w.toml" in se and not out.exists()
    code, _, se = run(["build", str(small), "-o", str(out), "--noise-size", "3"], capsys)
    assert code == 2 and "--noise-size" in se and not out.exists()
    code, _, se = run(["build", str(small), "-o", str(out), "--scale", "-1"], capsys)
    assert code == 2 and "--scale" in se


def test_config_parameters_reach_the_file(small, tmp_path, capsys):
    cfg = tmp_path / "w.toml"
    cfg.write_text("[wind]\nstrength = 2.5\namplitude = [0.1, 0.2, 0.3, 0.4]\n")
    out = tmp_path / "c.glb"
    code, _, se = run(["build", str(small), "-o", str(out), "--config", str(cfg), "-q",
                       "--no-ao", "--no-translucency"], capsys)
    assert code == 0, se
    code, so, _ = run(["inspect", str(out), "--json"], capsys)
    p = json.loads(so)["wind"]["parameters"]
    assert p["strength"] == 2.5 and p["amplitude"] == [0.1, 0.2, 0.3, 0.4]


def test_console_script_version():
    out = subprocess.run([sys.executable, "-m", "vegbake", "--version"], capture_output=True,
                         text=True, check=True)
    assert "vegbake" in out.stdout and "0.1.0" in out.stdout


def test_build_reuses_a_baked_leaf_set(small, tmp_path, capsys):
    leafdir = tmp_path / "leafset"
    code, _, se = run(["leaf", "make", str(leafdir), "--size", "64", "-q"], capsys)
    assert code == 0, se
    out = tmp_path / "l.glb"
    code, so, se = run(["build", str(small), "-o", str(out), "--leaf", str(leafdir), "--no-ao",
                        "--json"], capsys)
    assert code == 0, se
    assert json.loads(so)["counts"]["leaf_texture_size"] == 64
    code, so, _ = run(["inspect", str(out), "--json"], capsys)
    info = json.loads(so)
    assert info["leafTranslucency"] is True
    assert "KHR_materials_diffuse_transmission" in info["extensionsUsed"]
    code, _, se = run(["build", str(small), "-o", str(tmp_path / "x.glb"), "--leaf",
                       str(tmp_path / "nowhere")], capsys)
    assert code == 2 and "nowhere" in se and not (tmp_path / "x.glb").exists()


_LEAVE = """
import atexit, sys, threading, time
import vegbake.cli as c
atexit.register(lambda: print("atexit ran", flush=True))
class Tear:  # what the interpreter's teardown would run: the module's globals freed
    def __del__(self):
        print("teardown ran", flush=True)
keep = Tear()
if sys.argv[1] == "thread":
    threading.Thread(target=time.sleep, args=(0.3,)).start()
sys.stdout.write("unflushed ")
c._leave(3)
print("left to the interpreter", flush=True)
sys.exit(4)
"""


@pytest.mark.parametrize("case", ["plain", "thread", "warnings"])
def test_leave_skips_the_teardown_but_not_atexit_or_a_running_thread(tmp_path, case):
    """The console command ends with os._exit after the atexit handlers and a flush (the
    teardown of ~700 modules is 0.05-0.1 s of every build), except where the interpreter's
    exit matters: a non-daemon thread still running, or -W given."""
    script = tmp_path / "leave.py"
    script.write_text(_LEAVE)
    flags = ["-W", "default"] if case == "warnings" else []
    r = subprocess.run([sys.executable, *flags, str(script), case], capture_output=True, text=True,
                       timeout=60)
    if case == "plain":
        assert r.returncode == 3, r.stderr
        assert r.stdout == "unflushed atexit ran\n"  # the handler ran, the teardown did not
    else:
        assert r.returncode == 4, r.stderr
        assert "left to the interpreter" in r.stdout and "teardown ran" in r.stdout
