"""VSL -> JavaScript (float64, an ES module): the CPU twin of the shaders made from the same source.

JavaScript has no vector types, so the emitter infers the type of every expression (VSL types
every declaration) and writes vector arithmetic as calls into a small helper object ``V``
(component-wise with scalar broadcast, as GLSL), structs as plain objects, integer division
and conversions with ``Math.trunc``.  Context globals (``#context``) become leading parameters,
as in HLSL.  The maths runs in doubles, so the module equals the numpy oracle to rounding.
"""

from __future__ import annotations

import re

from .emit import _Emitter
from .parse import PRECEDENCE, Expr, Item, Module, Stmt, VslError

__all__ = ["emit_js", "HELPERS"]

#: The helper object the generated functions call (written at the top of the module).
HELPERS = """\
// Vector helpers: component-wise, a scalar broadcasts (GLSL semantics), arrays are vectors.
const V = {
  ew(a, b, f) {
    if (Array.isArray(a)) return Array.isArray(b) ? a.map((x, i) => f(x, b[i])) : a.map((x) => f(x, b));
    return Array.isArray(b) ? b.map((y) => f(a, y)) : f(a, b);
  },
  map(a, f) { return Array.isArray(a) ? a.map(f) : f(a); },
  add: (a, b) => V.ew(a, b, (x, y) => x + y),
  sub: (a, b) => V.ew(a, b, (x, y) => x - y),
  mul: (a, b) => V.ew(a, b, (x, y) => x * y),
  div: (a, b) => V.ew(a, b, (x, y) => x / y),
  neg: (a) => V.map(a, (x) => -x),
  max: (a, b) => V.ew(a, b, Math.max),
  min: (a, b) => V.ew(a, b, Math.min),
  pow: (a, b) => V.ew(a, b, Math.pow),
  clamp: (a, lo, hi) => V.min(V.max(a, lo), hi),
  mix: (a, b, t) => V.add(V.mul(a, V.sub(1, t)), V.mul(b, t)),
  dot: (a, b) => a.reduce((s, x, i) => s + x * b[i], 0),
  length: (a) => Math.sqrt(V.dot(a, a)),
  normalize: (a) => V.div(a, V.length(a)),
  cross: (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
  make(n, args, f = (x) => x) {
    const flat = args.flatMap((x) => (Array.isArray(x) ? x : [x]));
    return (flat.length === 1 ? Array(n).fill(flat[0]) : flat.slice(0, n)).map(f);
  },
  swizzle: (a, s) => [...s].map((c) => a['xyzwrgba'.indexOf(c) % 4]),
};
"""

_MATH = {"abs": "Math.abs", "floor": "Math.floor", "sin": "Math.sin", "cos": "Math.cos",
         "tanh": "Math.tanh", "exp": "Math.exp", "log": "Math.log", "sqrt": "Math.sqrt",
         "sign": "Math.sign"}
_VEC_BUILTIN = {"max": "V.max", "min": "V.min", "pow": "V.pow", "clamp": "V.clamp",
                "mix": "V.mix", "dot": "V.dot", "length": "V.length", "normalize": "V.normalize",
                "cross": "V.cross"}
_OPS = {"+": "V.add", "-": "V.sub", "*": "V.mul", "/": "V.div"}


def _vec_size(t: str) -> int:
    m = re.fullmatch(r"[iub]?vec([234])", t)
    return int(m.group(1)) if m else 0


def _scalar_of(t: str) -> str:
    return {"i": "int", "u": "uint", "b": "bool", "": "float"}[t[0] if t[0] in "iub" else ""] \
        if _vec_size(t) else t


def _is_int(t: str) -> bool:
    return _scalar_of(t) in ("int", "uint")


class _JsEmitter(_Emitter):
    def __init__(self, module: Module):
        super().__init__(module, "js")
        self.globals = {it.name: it.type for it in module.items if it.kind == "const"}
        for it in module.items:
            if it.kind == "struct" and it.block:
                self.globals[it.block[1]] = it.name
        self.scope: dict = {}

    # ---- types
    def typeof(self, e: Expr) -> str:
        k = e.kind
        if k == "num":
            return "uint" if e.text.endswith("u") else ("float" if re.search(r"[.eE]", e.text)
                                                        else "int")
        if k == "id":
            return self.scope.get(e.text) or self.globals.get(e.text) or ""
        if k == "member":
            base = self.typeof(e.args[0])
            if base in self.structs:
                return next(t for t, n, _ in self.structs[base].members if n == e.text)
            n = len(e.text)
            s = _scalar_of(base)
            return s if n == 1 else {"float": "", "int": "i", "uint": "u", "bool": "b"}[s] + f"vec{n}"
        if k == "index":
            base = self.typeof(e.args[0])
            m = re.fullmatch(r"mat[234]x([234])", base)
            if m:
                return f"vec{m.group(1)}"
            return _scalar_of(base) if _vec_size(base) else base
        if k == "unary":
            return "bool" if e.text == "!" else self.typeof(e.args[0])
        if k == "binary":
            if e.text in ("<", ">", "<=", ">=", "==", "!=", "&&", "||"):
                return "bool"
            a, b = (self.typeof(x) for x in e.args)
            return a if (_vec_size(a) or a.startswith("mat") or not _vec_size(b)) else b
        if k == "ternary":
            return self.typeof(e.args[1])
        if k == "call":
            name = e.text
            if name in self.funcs:
                return self.funcs[name].type
            if name in self.structs or _vec_size(name) or name.startswith("mat") or \
                    name in ("float", "int", "uint", "bool"):
                return name
            if name in ("dot", "length"):
                return "float"
            if name in ("all", "any"):
                return "bool"
            types = [self.typeof(a) for a in e.args]
            return next((t for t in types if _vec_size(t)), types[0] if types else "")
        raise VslError(f"{self.m.name}: no JS type for {k}")

    # ---- expressions
    def _expr(self, e: Expr) -> tuple[str, int]:
        k = e.kind
        if k == "num":
            return re.sub(r"[uf]$", "", e.text), 13
        if k == "member":
            base = self.typeof(e.args[0])
            inner = self.expr(e.args[0], 13)
            if base in self.structs:
                return f"{inner}.{e.text}", 13
            if len(e.text) == 1:
                return f"{inner}[{'xyzw'.index(e.text) if e.text in 'xyzw' else 'rgba'.index(e.text)}]", 13
            return f"V.swizzle({self.expr(e.args[0])}, '{e.text}')", 13
        if k == "unary":
            if _vec_size(self.typeof(e.args[0])):
                return f"V.neg({self.expr(e.args[0])})", 13
            return f"{e.text}{self.expr(e.args[0], 12)}", 12
        if k == "binary" and e.text in _OPS:
            a, b = (self.typeof(x) for x in e.args)
            if _vec_size(a) or _vec_size(b):
                return f"{_OPS[e.text]}({self.expr(e.args[0])}, {self.expr(e.args[1])})", 13
            if e.text == "/" and _is_int(a) and _is_int(b):
                return f"Math.trunc({self.expr(e.args[0])} / {self.expr(e.args[1])})", 13
        if k == "binary" and e.text in ("==", "!="):
            p = PRECEDENCE[e.text]
            return (f"{self.expr(e.args[0], p)} {e.text}= {self.expr(e.args[1], p + 1)}"), p
        if k == "ternary":
            c, a, b = e.args
            return f"{self.expr(c, 2)} ? {self.expr(a, 1)} : {self.expr(b, 1)}", 1
        if k == "call":
            return self._call(e), 13
        return super()._expr(e)

    def _call(self, e: Expr) -> str:
        name = e.text
        args = [self.expr(a) for a in e.args]
        if name in self.structs:
            members = [n for _, n, _ in self.structs[name].members]
            return "{ " + ", ".join(f"{n}: {a}" for n, a in zip(members, args)) + " }"
        n = _vec_size(name)
        if n:
            conv = ", Math.trunc" if _is_int(name) else ""
            if len(args) == n and not conv and all(not _vec_size(self.typeof(a)) for a in e.args):
                return f"[{', '.join(args)}]"
            return f"V.make({n}, [{', '.join(args)}]{conv})"
        if re.fullmatch(r"mat[234](x[234])?", name):
            return f"[{', '.join(args)}]"
        if name in ("int", "uint"):
            return f"Math.trunc({args[0]})"
        if name == "float":
            return self.expr(e.args[0], 13)
        if name in self.uses_ctx:
            args = self.ctx_list + args
        types = [self.typeof(a) for a in e.args]
        vector = any(_vec_size(t) for t in types)
        if name in _VEC_BUILTIN and (vector or name in ("mix", "clamp")):
            return f"{_VEC_BUILTIN[name]}({', '.join(args)})"
        if name in ("max", "min", "pow"):
            return f"Math.{name}({', '.join(args)})"
        if name in _MATH:
            return (f"V.map({args[0]}, {_MATH[name]})" if vector else
                    f"{_MATH[name]}({', '.join(args)})")
        if name in self.funcs:
            return f"{name}({', '.join(args)})"
        raise VslError(f"{self.m.name}: {name}() has no JavaScript spelling here")

    # ---- statements and items
    def stmt(self, s: Stmt, indent: str, header: bool = False) -> str:
        if s.kind == "decl":
            self.check_name(s.name, s.line)
            self.scope[s.name] = s.type
            if s.value is None:
                init = "{}" if s.type in self.structs else \
                    (f"[{', '.join(['0'] * _vec_size(s.type))}]" if _vec_size(s.type) else "0")
            else:
                init = self.expr(s.value)
            code = f"{'let' if s.mutable else 'const'} {s.name} = {init}"
            return code if header else code + ";"
        if s.kind == "assign" and s.op != "=":
            target = Stmt("assign", s.line, op="=", target=s.target,
                          value=Expr("binary", [s.target, s.value], s.op[0]))
            return self.stmt(target, indent, header)
        return super().stmt(s, indent, header)

    def _struct(self, it: Item):
        self.out.append(f"// {it.name}: an object of")
        self.out += [f"//   {n}: {t}{self.trailing(ln, ln)}" for t, n, ln in it.members]

    def _const(self, it: Item):
        self.check_name(it.name, it.line)
        self.line("", f"const {it.name} = {self.expr(it.value)};", self.trailing(it.line, it.end))

    def _func(self, it: Item):
        self.check_name(it.name, it.line)
        self.scope = {n: t for t, n in it.params}
        params = [n for _, n in it.params]
        if it.name in self.uses_ctx:
            params = self.ctx_list + params
        self.line("", f"export function {it.name}({', '.join(params)}) {{")
        self.block(it.body, "    ", it.end)
        self.out.append("}")


def emit_js(module: Module) -> str:
    """``module`` as a JavaScript ES module: its header comment, :data:`HELPERS`, the code."""
    lines = _JsEmitter(module).run().split("\n")
    k = next(i for i, ln in enumerate(lines) if not ln.startswith("//"))
    return "\n".join(lines[:k] + ["", HELPERS.rstrip("\n")] + lines[k:])
