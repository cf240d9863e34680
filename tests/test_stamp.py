"""Make integration: --depfile, the build stamp in asset extras, `vegbake stale`."""

import hashlib
import json
import os
import shutil

import pytest

from vegbake import __version__
from vegbake.cli import main
from vegbake.examples import write_example
from vegbake.io.depfile import depfile_text, make_escape
from vegbake.stamp import read_stamp, stale_reasons

FAST = ["--no-ao", "--no-translucency", "--noise-size", "16"]


def run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture
def tree_dir(tmp_path):
    src = tmp_path / "src"
    write_example(src / "oak.obj", "small", 0)
    return src


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _prereqs(depfile):
    """The prerequisites of the first rule of a make depfile (continuations joined)."""
    text = depfile.read_text().replace("\\\n", " ")
    first = text.splitlines()[0]
    target, deps = first.split(":", 1)
    return target.strip(), deps.split()


def test_depfile_lists_obj_mtl_textures_config_and_leaf_set(tree_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tree_dir / "bark.png").write_bytes(b"not read by the OBJ reader, still a dependency")
    mtl = tree_dir / "oak.mtl"
    mtl.write_text(mtl.read_text() + "map_Kd -s 1 1 1 bark.png\n")
    (tmp_path / "wind.toml").write_text("[wind]\nstrength = 0.5\n")
    code, _, se = run(["leaf", "make", "leafset", "--size", "32", "-q"], capsys)
    assert code == 0, se
    code, so, se = run(["build", "src/oak.obj", "-o", "out/oak.glb", "--depfile", "out/oak.glb.d",
                        "--config", "wind.toml", "--leaf", "leafset", "--json", *FAST], capsys)
    assert code == 0, se
    target, deps = _prereqs(tmp_path / "out/oak.glb.d")
    assert target == "out/oak.glb"
    assert deps[:3] == ["src/oak.obj", "src/oak.mtl", "src/bark.png"]
    assert deps[-1] == "wind.toml"
    manifest = json.loads((tmp_path / "leafset/leaf.json").read_text())
    leaf_files = {"leafset/leaf.json"} | {f"leafset/{e.get('npy') or e['png']}"
                                          for e in manifest["files"].values()}
    assert set(deps[3:-1]) == leaf_files
    # gcc -MP: an empty rule for every prerequisite but the first, so deleting one rebuilds
    lines = (tmp_path / "out/oak.glb.d").read_text().splitlines()
    assert "src/oak.mtl:" in lines and "wind.toml:" in lines and "src/oak.obj:" not in lines
    # the stamp hashes exactly the same files
    stamp = read_stamp(tmp_path / "out/oak.glb")
    assert [e["path"] for e in stamp["inputs"]] == [f"../{d}" for d in deps]
    assert all(e["sha256"] == _sha(tmp_path / d) for e, d in zip(stamp["inputs"], deps))
    assert json.loads(so)["inputs"] == deps


def test_depfile_escapes_make_specials():
    assert make_escape("a b/c#d$e.obj") == "a\\ b/c\\#d$$e.obj"
    assert depfile_text("o.glb", ["x y.obj", "z.mtl"]) == "o.glb: \\\n  x\\ y.obj \\\n  z.mtl\nz.mtl:\n"


def test_stamp_is_deterministic_and_records_version_inputs_options(tree_dir, tmp_path, capsys):
    outs = [tmp_path / "a" / "oak.glb", tmp_path / "b" / "oak.glb"]
    for out in outs:
        code, _, se = run(["build", str(tree_dir / "oak.obj"), "-o", str(out), "-q", *FAST], capsys)
        assert code == 0, se
    assert outs[0].read_bytes() == outs[1].read_bytes()
    stamp = read_stamp(outs[0])
    assert stamp["version"] == __version__
    assert stamp["source"] == "../src/oak.obj"
    assert stamp["inputs"][0] == {"path": "../src/oak.obj", "sha256": _sha(tree_dir / "oak.obj")}
    opts = stamp["options"]
    assert opts["bake"]["ao"] is False and "ao_rays" not in opts["bake"]  # unused: dropped
    assert opts["wind"]["noise_size"] == 16 and opts["load"]["up_axis"] == "Y"
    # normalised: lower-case z and an explicit default give the same stamp as their equivalents
    for extra, out in ((["--up-axis", "z"], "z1.glb"), (["--up-axis", "Z"], "z2.glb"),
                       (["--leaf-size", "64"], "ls.glb")):
        run(["build", str(tree_dir / "oak.obj"), "-o", str(tmp_path / "a" / out), "-q", *FAST,
             *extra], capsys)
    assert (tmp_path / "a/z1.glb").read_bytes() == (tmp_path / "a/z2.glb").read_bytes()
    # --leaf-size cannot matter with HL2 off: the same options, so the same bytes
    assert read_stamp(tmp_path / "a/ls.glb")["options"] == opts
    assert (tmp_path / "a/ls.glb").read_bytes() == outs[0].read_bytes()


def test_stale_exit_codes_and_reasons(tree_dir, tmp_path, capsys):
    out = tmp_path / "out" / "oak.glb"
    obj = tree_dir / "oak.obj"
    code, _, se = run(["build", str(obj), "-o", str(out), "-q", *FAST], capsys)
    assert code == 0, se
    assert run(["stale", str(out)], capsys)[:2] == (0, f"{out}: up to date\n")  # as for many
    assert run(["stale", str(out), "-q"], capsys)[:2] == (0, "")
    assert run(["stale", str(out), *FAST], capsys)[0] == 0  # same options: up to date
    os.utime(obj, (1, 1))  # a new mtime alone is no change: the stamp is by content
    assert run(["stale", str(out)], capsys)[0] == 0
    code, so, _ = run(["stale", str(out), "--no-ao", "--no-translucency", "--noise-size", "32"], capsys)
    assert code == 1 and "option wind.noise_size was 16, now 32" in so
    # a --screen-height budget changes texture sizes and AO rays: a different build
    code, so, _ = run(["stale", str(out), *FAST, "--screen-height", "200"], capsys)
    assert code == 1 and "option lod" in so
    assert run(["stale", str(out), *FAST, "--lod-error", "0.5"], capsys)[0] == 0  # no chain: unused
    with open(obj, "a") as fh:
        fh.write("# edited\n")
    code, so, _ = run(["stale", str(out)], capsys)
    assert code == 1 and "input ../src/oak.obj changed" in so and so.count("\n") == 1
    mtl = tree_dir / "oak.mtl"
    mtl.unlink()
    assert "input ../src/oak.mtl is missing" in stale_reasons(out)
    code, so, _ = run(["stale", str(out), "--json"], capsys)
    rec = json.loads(so)["outputs"][0]
    assert code == 1 and rec["stale"] and len(rec["reasons"]) == 2
    assert run(["stale", str(tmp_path / "none.glb")], capsys)[0] == 1
    foreign = tmp_path / "foreign.glb"
    shutil.copy(out, foreign)
    data = bytearray(foreign.read_bytes())
    i = data.find(b'"vegbake_build"')
    data[i:i + 15] = b'"someone_elses"'
    foreign.write_bytes(bytes(data))
    code, so, _ = run(["stale", str(foreign)], capsys)
    assert code == 1 and "no vegbake build stamp" in so


def test_stale_notices_a_new_input_and_a_gltf_buffer(tree_dir, tmp_path, capsys):
    obj = tree_dir / "oak.obj"
    text = obj.read_text().replace("mtllib oak.mtl", "mtllib other.mtl")
    obj.write_text(text)
    out = tmp_path / "out" / "oak.gltf"
    code, _, se = run(["build", str(obj), "-o", str(out), "-q", *FAST], capsys)
    assert code == 0, se
    assert stale_reasons(out) == []
    (tree_dir / "other.mtl").write_text("newmtl Bark\n")
    assert stale_reasons(out) == ["new input ../src/other.mtl"]
    (tree_dir / "other.mtl").unlink()
    out.with_suffix(".bin").write_bytes(b"short")
    assert stale_reasons(out) == ["its buffer oak.bin has the wrong size"]


def test_depfile_of_a_gltf_input_lists_its_buffer(tree_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, se = run(["build", "src/oak.obj", "-o", "mid/oak.gltf", "-q", *FAST], capsys)
    assert code == 0, se
    code, _, se = run(["build", "mid/oak.gltf", "-o", "out/oak.glb", "--depfile", "out/oak.d",
                       "-q", *FAST], capsys)
    assert code == 0, se
    assert _prereqs(tmp_path / "out/oak.d") == ("out/oak.glb", ["mid/oak.gltf", "mid/oak.bin"])
    out = tmp_path / "out/oak.glb"
    assert stale_reasons(out) == []
    (tmp_path / "mid/oak.bin").write_bytes(b"x")
    assert stale_reasons(out) == ["input ../mid/oak.bin changed"]
