"""`vegbake shaders OUT/`: every stage expanded, and each file compiles as it is written
(glslangValidator for Vulkan and OpenGL GLSL, naga through wgpu for WGSL)."""

from __future__ import annotations

import json
import re
import subprocess

import pytest

from vegbake import shaders
from vegbake.cli import main
from vegbake.shaders.export import export_shaders, stage_files, to_opengl

from gpu_util import glslang, requires_glslang, requires_gpu


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    d = tmp_path_factory.mktemp("shaders")
    out = {}
    for lang, target in (("glsl", "vulkan"), ("glsl", "opengl"), ("wgsl", "vulkan")):
        folder = d / f"{lang}-{target}"
        with pytest.raises(SystemExit) as e:
            main(["shaders", str(folder), "--lang", lang, "--target", target, "-q"])
        assert e.value.code == 0
        out[(lang, target)] = folder
    return out


def _files(folder):
    return sorted(p for p in folder.iterdir() if p.name != "shaders.json")


def test_every_stage_and_variant_is_written_expanded(written):
    for (lang, target), folder in written.items():
        man = json.loads((folder / "shaders.json").read_text())
        assert sorted(m["file"] for m in man) == [p.name for p in _files(folder)]
        assert {m["source"] for m in man} == set(stage_files(lang))
        for p in _files(folder):
            text = p.read_text()
            assert "#include" not in text and "{{" not in text, p.name
    names = [p.name for p in _files(written[("glsl", "vulkan")])]
    # tree.vert has two switches (4 variants), animate.comp one (2)
    assert sum(n.startswith("tree.") for n in names) == 4
    assert sum(n.startswith("animate.") for n in names) == 2


def test_vulkan_output_is_the_viewers_source(written):
    p = written[("glsl", "vulkan")] / "animate.leaves1.comp"
    body = shaders.load("animate.comp", "glsl", WIND_GROUP=0, LEAVES=1)
    text = p.read_text()
    # the same code, plus a comment header after #version
    assert [ln for ln in text.splitlines() if not ln.startswith("// vegbake") and
            not ln.startswith("// variables") and not ln.startswith("// generated")] == \
        body.splitlines()


def test_opengl_has_combined_samplers_and_no_sets(written):
    for p in _files(written[("glsl", "opengl")]):
        text = p.read_text()
        code = "\n".join(ln for ln in text.splitlines() if not ln.strip().startswith("//"))
        assert not re.search(r"\bset\s*=", code), p.name
        assert not re.search(r"\btexture2D\s+\w+\s*;|\buniform\s+sampler(Shadow)?\s+\w+\s*;", code)
        assert "sampler2D(" not in code and "GL_EXT_samplerless" not in code
        # bindings unique per OpenGL binding space
        seen = {}
        man = {m["file"]: m for m in json.loads((p.parent / "shaders.json").read_text())}
        for b in man[p.name]["bindings"]:
            key = (b["kind"], b["binding"])
            assert key not in seen, (p.name, key)
            seen[key] = b["name"]
    frag = (written[("glsl", "opengl")] / "leaves.frag").read_text()
    assert re.search(r"uniform sampler2DShadow shadow_map;", frag)
    assert re.search(r"uniform sampler2D albedo_tex;", frag)


def test_to_opengl_rewrites_a_small_shader():
    src = ("#version 450\nlayout(set = 1, binding = 3) uniform texture2D t;\n"
           "layout(set = 1, binding = 4) uniform sampler s;\n"
           "layout(std140, set = 2, binding = 0) uniform U { vec4 a; } u;\n"
           "layout(location = 0) out vec4 o;\n"
           "void main() { o = texture(sampler2D(t, s), vec2(0.5)) * u.a; }\n")
    text, bindings = to_opengl(src)
    assert "layout(binding = 0) uniform sampler2D t;" in text
    assert "layout(std140, binding = 0) uniform U" in text
    assert "texture(t, vec2(0.5))" in text and "sampler s" not in text
    assert [(b["name"], b["kind"], b["vulkan"]) for b in bindings] == \
        [("t", "texture unit", [1, 3]), ("U", "uniform block", [2, 0])]


@requires_glslang()
@pytest.mark.parametrize("target,flag", [("vulkan", "-V"), ("opengl", "-G")])
def test_glsl_files_compile(written, target, flag, tmp_path):
    files = _files(written[("glsl", target)])
    assert len(files) >= 9
    for p in files:
        proc = subprocess.run([glslang(), flag, str(p), "-o", str(tmp_path / "x.spv")],
                              capture_output=True, text=True)
        assert proc.returncode == 0, f"{p.name}: {proc.stdout}{proc.stderr}"
    if target == "opengl":  # and as plain OpenGL GLSL (no SPIR-V), as a GL driver compiles it
        for p in files:
            proc = subprocess.run([glslang(), str(p)], capture_output=True, text=True)
            assert proc.returncode == 0, f"{p.name}: {proc.stdout}{proc.stderr}"


@requires_gpu()
def test_wgsl_files_compile_with_naga(written):
    import wgpu

    device = wgpu.gpu.request_adapter_sync().request_device_sync()
    files = _files(written[("wgsl", "vulkan")])
    assert len(files) >= 8
    for p in files:
        device.create_shader_module(label=p.name, code=p.read_text())  # naga parses + validates


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    code, _, err = run(["shaders", str(tmp_path / "o"), "--lang", "wgsl", "--target", "opengl"],
                       capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "GLSL only" in err
    code, _, err = run(["shaders", str(tmp_path / "o"), "-D", "NOPE=1"], capsys)
    assert code == 2 and "NOPE" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(["shaders", str(tmp_path / "o"), "-D", "POISSON_TAPS"], capsys)
    assert code == 2 and "NAME=VALUE" in err
    assert not (tmp_path / "o").exists()


def test_define_overrides_a_constant(tmp_path):
    files = export_shaders("glsl", "opengl", {"POISSON_TAPS": 12})
    frag = next(f for f in files if f.name == "leaves.frag")
    assert frag.variables["POISSON_TAPS"] == 12 and "12" in frag.text


def test_webgl_chunk_in_the_repo_is_current():
    """js/three/ uses wind.glsl converted to GLSL ES 3.00; a change to wind.glsl must be
    regenerated into it (the browser test then holds it to the oracle).  The ES module is the
    repository's one copy; the plain chunk is the same text, written only on demand."""
    from consumers import ROOT

    files = {f.name: f.text for f in export_shaders("glsl", "webgl")}
    committed = (ROOT / "js/three/vegbake-wind.glsl.js").read_text()
    assert committed == files["vegbake-wind.glsl.js"], \
        "js/three/vegbake-wind.glsl.js is stale: run `vegbake shaders js/three --target webgl`"
    # the module's default export is the plain chunk, to the letter
    body = committed.split("export default `\n", 1)[1].rsplit("`;\n", 1)[0]
    assert body.replace("\\`", "`").replace("\\${", "${").replace("\\\\", "\\") == \
        files["wind.webgl.glsl"]
    tracked = subprocess.run(["git", "ls-files", "js/three"], cwd=ROOT, capture_output=True,
                             text=True).stdout.split()
    if tracked:  # a git checkout: the plain chunk is not committed a second time
        assert "js/three/wind.webgl.glsl" not in tracked


@requires_glslang()
def test_webgl_chunk_compiles_as_glsl_es_300(tmp_path):
    chunk = next(f.text for f in export_shaders("glsl", "webgl") if f.name == "wind.webgl.glsl")
    assert "layout(" not in chunk and "buffer" not in chunk.split("// Branch fetches")[1]
    src = ("#version 300 es\nprecision highp float;\nprecision highp int;\n" + chunk +
           "in vec4 w; in vec4 r; in vec4 pv; in vec4 cx; in vec4 cy; in vec4 cz;\nvoid main() {\n"
           "  vec3 d = wind_branch_offset(w, r, mat3x4(cx, cy, cz));\n"
           "  WindLeaf l = wind_leaf(w.xyz, vec3(0.0, 1.0, 0.0), vec3(1.0, 0.0, 0.0), pv, d);\n"
           "  gl_Position = vec4(l.position + l.normal + l.tangent, 1.0);\n}\n")
    f = tmp_path / "chunk.vert"
    f.write_text(src)
    proc = subprocess.run([glslang(), str(f)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
