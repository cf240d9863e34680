"""VSL, the one source of the wind and lighting maths: the generator's translations, its
refusals (one line naming the source line), and that the loader serves what it generates."""

from __future__ import annotations

import re
import subprocess

import pytest

from vegbake import shaders
from vegbake.shaders.vsl import SOURCES, VslError, generate
from vegbake.shaders.vsl.emit import emit
from vegbake.shaders.vsl.parse import parse

from gpu_util import glslang, requires_glslang, requires_gpu

SNIPPET = """// a doc comment
#target hlsl
#define T_PARAMS Texture2D<float4> tex
#define T_ARGS tex
#end
#context T tex
extern vec3 fetch(ivec2 i);

struct Pair {
    vec3 a;   // first
    float b;
};

const float K = 2.0;

float pick(float x, int j) {
    float y = x > 0.0 ? x : -x;
    int m = j & 3 + 1;
    for (int n = 0; n < 4; n++) {
        y += float(n);
    }
    return y * K + float(m);
}

// uses the resource through fetch()
Pair make(float x) {
    vec3 v = vec3(x) + fetch(ivec2(1));
    return Pair(v, pick(x, 2));
}
#only wgsl glsl
vec3 lit(vec3 c) {
    return select(c, c * 2.0, lessThanEqual(c, vec3(0.5)));
}
"""


def test_snippet_in_each_target():
    m = parse(SNIPPET, "snippet.vsl")
    wgsl, glsl, hlsl = (emit(m, t) for t in ("wgsl", "glsl", "hlsl"))
    # WGSL: typed let/var, select for ?:, bitwise operands bracketed, struct members
    assert "let y0" not in wgsl and "var y: f32 = select(-x, x, x > 0.0);" in wgsl
    assert "let m: i32 = j & (3 + 1);" in wgsl
    assert "for (var n: i32 = 0; n < 4; n++) {" in wgsl
    assert "    a: vec3<f32>,  // first" in wgsl and "const K: f32 = 2.0;" in wgsl
    assert "return select(c, c * 2.0, (c <= vec3<f32>(0.5)));" in wgsl
    # GLSL: the source's own spelling; vector select is mix with a bvec
    assert "float y = x > 0.0 ? x : -x;" in glsl and "int m = j & 3 + 1;" in glsl
    assert "return mix(c, c * 2.0, lessThanEqual(c, vec3(0.5)));" in glsl
    # HLSL: resources passed as parameters, struct constructors, casts for splats, no #only fn
    assert "Pair make(T_PARAMS, float x) {" in hlsl
    assert "float3 v = ((float3)(x)) + fetch(T_ARGS, ((int2)(1)));" in hlsl
    assert "return vb_make_Pair(v, pick(x, 2));" in hlsl
    assert "float pick(float x, int j) {" in hlsl          # no resource: no extra parameter
    assert "static const float K = 2.0;" in hlsl and "lit(" not in hlsl
    assert "#define T_PARAMS" in hlsl and "#define T_PARAMS" not in wgsl
    for text in (wgsl, glsl, hlsl):
        assert text.startswith("// a doc comment\n")
        assert "// uses the resource through fetch()" in text


@pytest.mark.parametrize("source,message", [
    ("void f(out float x) {\n}\n", "in/out parameters"),
    ("float f(float x) {\n    x = 1.0;\n    return x;\n}\n", "assigns its parameter 'x'"),
    ("float f(float x) {\n    if (x > 0.0) return x;\n    return 0.0;\n}\n", "needs braces"),
    ("float f(float x) {\n    float sample = x;\n    return sample;\n}\n", "reserved"),
    ("float f(float x) {\n    while (x > 0.0) {\n    }\n    return x;\n}\n", "`while` is not VSL"),
    ("#target msl\n#end\n", "not one of"),
    ("#pragma once\n", "unknown directive"),
    ("float f(float x) {\n    return x $ 2.0;\n}\n", "unexpected character"),
])
def test_refusals_name_the_line(source, message):
    with pytest.raises(VslError, match=message) as e:
        emit(parse(source, "bad.vsl"), "wgsl")
    assert "bad.vsl:" in str(e.value) and "\n" not in str(e.value)


def test_the_loader_serves_the_generated_files():
    for stem, langs in SOURCES.items():
        for lang, ext in ((x, x) for x in langs):
            assert shaders.read_source(f"{stem}.{ext}", lang) == generate(stem, lang)
            assert f"{stem}.{ext}" in shaders.list_shaders(lang)


def test_no_hand_kept_twin_is_left():
    """The wind and lighting includes exist only as VSL: no file of theirs in wgsl/ or glsl/."""
    from importlib import resources

    root = resources.files("vegbake.shaders")
    for stem in SOURCES:
        for lang in ("wgsl", "glsl", "hlsl"):
            assert not root.joinpath(lang, f"{stem}.{lang}").is_file(), f"{lang}/{stem}.{lang}"
        assert root.joinpath("source", f"{stem}.vsl").is_file()


def test_generation_is_deterministic_and_keeps_template_variables():
    for stem, langs in SOURCES.items():
        for lang in langs:
            a = generate(stem, lang)
            assert a == emit(parse(shaders.vsl.source_text(stem), "x"), lang)
            assert set(re.findall(r"\{\{\s*(\w+)\s*\}\}", a)) <= set(shaders.DEFAULTS)


@requires_glslang()
def test_snippet_compiles_as_glsl_and_hlsl(tmp_path):
    m = parse(SNIPPET, "snippet.vsl")
    glsl = ("#version 450\nlayout(set = 0, binding = 0) uniform texture2D tex;\n"
            "vec3 fetch(ivec2 i) { return vec3(i, 0.0); }\n" + emit(m, "glsl") +
            "layout(local_size_x = 1) in;\nlayout(std430, binding = 1) buffer O { vec4 o[]; };\n"
            "void main() { Pair p = make(1.5); o[0] = vec4(p.a + lit(p.a), p.b); }\n")
    hlsl = (emit(m, "hlsl").replace("#end", "") +
            "float3 fetch(T_PARAMS, int2 i) { return tex.Load(int3(i, 0)).rgb; }\n")
    # HLSL: fetch is defined by the target block in real sources; here after its declaration
    hlsl = hlsl.replace("Pair make(", "float3 fetch(T_PARAMS, int2 i);\nPair make(", 1)
    hlsl += ("[[vk::binding(0, 0)]] Texture2D<float4> t0;\n"
             "[[vk::binding(1, 0)]] RWStructuredBuffer<float4> o;\n"
             "[numthreads(1, 1, 1)] void main() { Pair p = make(t0, 1.5); o[0] = float4(p.a, p.b); }\n")
    for text, args in ((glsl, ["-V", "-S", "comp"]), (hlsl, ["-D", "-V", "-S", "comp", "-e", "main"])):
        f = tmp_path / "s.src"
        f.write_text(text)
        proc = subprocess.run([glslang(), *args, str(f), "-o", str(tmp_path / "s.spv")],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr + text


@requires_gpu()
def test_snippet_compiles_as_wgsl_with_naga():
    from vegbake.viewer.gpu import get_device

    wgsl = ("@group(0) @binding(0) var tex: texture_2d<f32>;\n"
            "fn fetch(i: vec2<i32>) -> vec3<f32> { return textureLoad(tex, i, 0).rgb; }\n"
            + emit(parse(SNIPPET, "snippet.vsl"), "wgsl") +
            "@group(0) @binding(1) var<storage, read_write> o: array<vec4<f32>>;\n"
            "@compute @workgroup_size(1) fn main() { let p = make(1.5); "
            "o[0] = vec4<f32>(p.a + lit(p.a), p.b); }\n")
    get_device().create_shader_module(code=wgsl)


# ------------------------------------------------------------------ JavaScript (js/wind.mjs)
def test_js_wind_module_in_the_repo_is_current():
    """js/wind.mjs is generated from source/wind.vsl: the committed bytes are the output."""
    from consumers import ROOT

    from vegbake.shaders.export import js_files

    (f,) = js_files()
    assert (ROOT / "js/wind.mjs").read_text() == f.text, \
        "js/wind.mjs is stale: run `vegbake shaders js --lang js --force`"


_JS_RUN = """
import { readFileSync, writeFileSync } from 'node:fs';
const m = await import(process.argv[2]);
const d = JSON.parse(readFileSync(process.argv[3], 'utf8'));
const params = m.windParams(d.params);
const noise = { values: d.noise, size: d.size, stride: 3 };
const out = [];
for (const t of d.times) {
  for (let i = 0; i < d.pos.length; i++) {
    const curve = [0, 1, 2].map((c) => d.curve[i].map((level) => level[c]));
    const b = m.animateBark(d.pos[i], d.weights[i], d.rows[i], d.table, noise, params, t,
                            d.levels, curve);
    const l = m.animateLeaf(d.pos[i], d.nrm[i], d.weights[i], d.rows[i], d.pivot[i], d.table,
                            noise, params, t, d.levels, curve);
    out.push([...b, ...l.position, ...l.normal]);
  }
}
writeFileSync(process.argv[4], JSON.stringify(out));
"""


def test_js_wind_equals_oracle(tmp_path, rng):
    """The generated float64 module against the numpy oracle: rounding only (<= 1e-9 of the
    height), with --compact rows (65535 = none), 2 and 4 levels."""
    import json

    import numpy as np

    from consumers import ROOT, node
    from test_shaders import _random_inputs
    from vegbake.wind import animate
    from vegbake.wind.params import WindParams

    if node() is None:
        pytest.skip("node is not installed")
    inp = _random_inputs(rng, n=300, rows=20, size=16)
    rows = inp["rows"].copy()
    rows[rows < 0] = 65535                       # a --compact file's "none"
    times = [0.0, 0.73, 41.25]
    for levels in (4, 2):
        params = WindParams(strength=1.4, direction=37.0, push=0.7, leaf_turn=0.5,
                            gust_scale=2.5).resolved(inp["height"],
                                                     level_length=inp["level_length"])
        data = dict(params=params.to_extension(), times=times, levels=levels,
                    pos=inp["pos"].tolist(), nrm=inp["nrm"].tolist(),
                    weights=inp["weights"].tolist(), rows=rows.tolist(),
                    pivot=inp["pivot"].tolist(), curve=inp["curve"].tolist(),
                    table=inp["table"].ravel().tolist(), noise=inp["noise"].ravel().tolist(),
                    size=int(inp["noise"].shape[0]))
        (tmp_path / "in.json").write_text(json.dumps(data))
        (tmp_path / "run.mjs").write_text(_JS_RUN)
        proc = subprocess.run([node(), str(tmp_path / "run.mjs"), str(ROOT / "js/wind.mjs"),
                               str(tmp_path / "in.json"), str(tmp_path / "out.json")],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        got = np.array(json.loads((tmp_path / "out.json").read_text())).reshape(len(times), -1, 9)
        h = inp["height"]
        for k, t in enumerate(times):
            bark = animate.animate_bark(inp["pos"], inp["weights"], inp["rows"], inp["packed"],
                                        inp["noise"], params, t, levels, inp["curve"])
            leaf, nrm = animate.animate_leaves(inp["pos"], inp["nrm"], inp["weights"],
                                               inp["rows"], inp["pivot"], inp["packed"],
                                               inp["noise"], params, t, levels, inp["curve"])
            assert np.abs(bark - inp["pos"]).max() > 1e-3 * h
            assert np.abs(got[k, :, :3] - bark).max() <= 1e-9 * h
            assert np.abs(got[k, :, 3:6] - leaf).max() <= 1e-9 * h
            assert np.abs(got[k, :, 6:] - nrm).max() <= 1e-9
            print(f"js vs oracle, {levels} levels, t={t}: bark "
                  f"{np.abs(got[k, :, :3] - bark).max() / h:.2g}, leaves "
                  f"{np.abs(got[k, :, 3:6] - leaf).max() / h:.2g} of the height")
