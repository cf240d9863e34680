"""vegbake.viewer.ffi_types: cffi parses wgpu's type strings with only the typedef names they
mention, and gets the same types."""

from __future__ import annotations

import pytest

cffi = pytest.importorskip("cffi")
_ffi = pytest.importorskip("wgpu.backends.wgpu_native._ffi")

from vegbake.viewer.ffi_types import speed_up  # noqa: E402

#: What wgpu-py asks for (``ffi.new("T *")``, arrays, callbacks) and a few harder shapes.
TYPES = ["WGPUTextureDescriptor *", "WGPURenderPassColorAttachment[]", "WGPUBufferDescriptor *",
         "WGPUBindGroupEntry[4]", "WGPURenderPipelineDescriptor *", "WGPUChainedStruct *",
         "WGPUTextureFormat", "WGPUBufferMapCallback", "uint32_t *", "WGPUStringView",
         "WGPUVertexAttribute[]", "int32_t[3]", "WGPUDeviceDescriptor *"]


def _ffi_pair():
    header = _ffi.get_wgpu_header()
    plain, fast = cffi.FFI(), cffi.FFI()
    plain.cdef(header)
    fast.cdef(header)
    assert speed_up(fast) and speed_up(fast)          # idempotent
    return plain, fast


def _describe(ffi, t):
    tp = ffi.typeof(t)
    out = [ffi.getctype(tp), tp.kind]
    for part in (getattr(tp, "item", None), tp):
        if part is not None and part.kind == "struct":
            out.append([(name, ffi.getctype(f.type), f.offset) for name, f in part.fields])
    if tp.kind != "function" and not t.endswith("[]"):
        out.append(ffi.sizeof(tp))
    return out


def test_the_fast_parser_gives_the_same_types_from_a_fraction_of_the_source(monkeypatch):
    plain, fast = _ffi_pair()
    seen = {}
    import cffi.cparser as cparser

    real = cparser._get_parser

    class Counting:
        def __init__(self, p):
            self.p = p

        def parse(self, text, *a, **k):
            seen.setdefault(id(current[0]), []).append(text.count("typedef int"))
            return self.p.parse(text, *a, **k)

    current = [None]
    monkeypatch.setattr(cparser, "_get_parser", lambda: Counting(real()))
    for t in TYPES:
        current[0] = plain
        a = _describe(plain, t)
        current[0] = fast
        b = _describe(fast, t)
        assert a == b, t
    typedefs_plain, typedefs_fast = seen[id(plain)], seen[id(fast)]
    assert len(typedefs_plain) == len(typedefs_fast) == len(TYPES)
    # every plain parse declared the header's ~430 typedef names; the fast one those it names
    assert min(typedefs_plain) > 300 and max(typedefs_fast) <= 8, (typedefs_plain, typedefs_fast)


def test_a_bad_type_string_still_raises_and_leaves_the_parser_whole():
    plain, fast = _ffi_pair()
    n = len(fast._parser._declarations)
    for ffi in (plain, fast):
        with pytest.raises(cffi.CDefError):
            ffi.typeof("WGPUNoSuchType *")
    assert len(fast._parser._declarations) == n
    assert _describe(fast, "WGPUTextureDescriptor *") == _describe(plain, "WGPUTextureDescriptor *")


def test_speed_up_leaves_an_unknown_object_alone():
    assert speed_up(object()) is False
