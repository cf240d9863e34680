"""VSL -> WGSL, GLSL 4.50 and HLSL: one emitter, three small tables of spellings.

The emitter keeps the source's expression trees exactly (the same operations in the same
order, so the WGSL gives the same frames as the hand-written file it replaced), its
parentheses, and its comments (own-line ones before the statement they precede, trailing ones
at the end of the emitted line).
"""

from __future__ import annotations

import re

from .parse import PRECEDENCE, Expr, Item, Module, Stmt, VslError

__all__ = ["emit"]

_SCALARS = {"float": ("f32", "float"), "int": ("i32", "int"), "uint": ("u32", "uint"),
            "bool": ("bool", "bool")}
_VECTORS = {"": "float", "i": "int", "u": "uint", "b": "bool"}

#: builtins spelled differently (WGSL, HLSL); GLSL is VSL's own spelling
_RENAME = {"wgsl": {"inversesqrt": "inverseSqrt"},
           "hlsl": {"mix": "lerp", "fract": "frac", "inversesqrt": "rsqrt"}}
_COMPARE = {"lessThan": "<", "lessThanEqual": "<=", "greaterThan": ">",
            "greaterThanEqual": ">=", "equal": "==", "notEqual": "!="}

_RESERVED = {
    "wgsl": {"fn", "let", "var", "const", "struct", "loop", "override", "ptr", "array", "atomic",
             "sampler", "texture", "enable", "alias", "f32", "i32", "u32", "true", "false",
             "switch", "case", "default", "while", "discard", "target", "module"},
    "glsl": {"in", "out", "inout", "input", "output", "sample", "filter", "common", "partition",
             "active", "superp", "half", "fixed", "buffer", "shared", "patch", "subroutine"},
    "hlsl": {"in", "out", "inout", "line", "point", "triangle", "sample", "linear", "centroid",
             "precise", "uniform", "shared", "static", "texture", "vector", "matrix", "pass",
             "technique", "string", "register", "half", "double", "dword", "sampler",
             "snorm", "unorm", "nointerpolation", "groupshared", "compile", "globallycoherent"},
    "js": {"function", "var", "new", "delete", "this", "class", "yield", "await", "typeof",
           "instanceof", "with", "export", "import", "super", "let", "package", "interface",
           "private", "protected", "public", "implements", "enum", "arguments", "eval", "V"},
}
WIDTH = 100


def _type(t: str, target: str) -> str:
    if target == "glsl":
        return t
    if t in _SCALARS:
        return _SCALARS[t][0 if target == "wgsl" else 1]
    m = re.fullmatch(r"([iub]?)vec([234])", t)
    if m:
        scalar = _VECTORS[m.group(1)]
        if target == "wgsl":
            return f"vec{m.group(2)}<{_SCALARS[scalar][0]}>"
        return f"{scalar}{m.group(2)}"
    m = re.fullmatch(r"mat([234])(?:x([234]))?", t)
    if m:
        c, r = m.group(1), m.group(2) or m.group(1)
        # GLSL matCxR (C columns of R) -> HLSL floatCxR (C rows of R): m[i][j] is the same value
        return f"mat{c}x{r}<f32>" if target == "wgsl" else f"float{c}x{r}"
    return t


def _is_vector(t: str) -> bool:
    return bool(re.fullmatch(r"[iub]?vec[234]", t))


class _Emitter:
    def __init__(self, module: Module, target: str):
        self.m, self.t = module, target
        self.out: list[str] = []
        self.own = sorted(module.own)
        self.k = 0
        self.prev_end = 0
        self.structs = {it.name: it for it in module.items if it.kind == "struct"}
        self.funcs = {it.name: it for it in module.items if it.kind in ("func", "extern")}
        self.ctx_name, self.ctx_list = next(iter(module.contexts.items()), ("", []))
        self.ctx_ids = set(self.ctx_list)
        self.uses_ctx = self._context_users() if target in ("hlsl", "js") else set()

    # ---- context (HLSL): which functions take the resources as parameters
    def _context_users(self) -> set:
        users = {n for n, it in self.funcs.items() if it.kind == "extern" and self.ctx_name}
        changed = True
        while changed:
            changed = False
            for it in self.m.items:
                if it.kind == "func" and it.name not in users and self._mentions(it.body, users):
                    users.add(it.name)
                    changed = True
        return users

    def _mentions(self, stmts, users) -> bool:
        found = []

        def visit(e):
            if e is None:
                return
            if e.kind == "id" and e.text in self.ctx_ids:
                found.append(e)
            if e.kind == "call" and e.text in users:
                found.append(e)
            for a in e.args:
                visit(a)

        def walk(ss):
            for s in ss:
                for e in (s.value, s.target):
                    visit(e)
                walk(s.body)
                walk(s.orelse)
                walk([x for x in (s.init, s.update) if x])

        walk(stmts)
        return bool(found)

    # ---- comments
    def gap(self, line: int):
        """Keep the source's blank line before ``line`` (directive lines do not count)."""
        j = line - 1
        while j in self.m.directive:
            j -= 1
        if j in self.m.blank and self.out and self.out[-1] != "" and not self.out[-1].endswith("{"):
            self.out.append("")

    def flush(self, line: int, indent: str, gap: bool = True):
        while self.k < len(self.own) and self.own[self.k][0] < line:
            self.gap(self.own[self.k][0])
            self.out.append(indent + self.own[self.k][1])
            self.k += 1
        if gap:
            self.gap(line)

    def trailing(self, a: int, b: int) -> str:
        notes = [self.m.trailing[ln] for ln in range(a, b + 1) if ln in self.m.trailing]
        return ("  " + " ".join(notes)) if notes else ""

    def line(self, indent: str, code: str, note: str = ""):
        """Append ``code`` wrapped at WIDTH: at the shallowest bracket depth, after ', ' or
        before ' + ', ' - ', ' * ', ' / ', ' ? ', ' : ', as far right as fits."""
        text, cont = indent + code, indent + "        "
        while len(text) > WIDTH:
            depth, best = 0, None
            for j, ch in enumerate(text[:WIDTH]):
                # brackets, and a type's <...> (written without spaces, unlike the operators)
                if ch in "([" or (ch == "<" and text[j + 1:j + 2] not in (" ", "=", "<")):
                    depth += 1
                elif ch in ")]" or (ch == ">" and text[j - 1] not in " ->"):
                    depth -= 1
                cut = j + 2 if text.startswith(", ", j) else \
                    j if text[j:j + 3] in (" + ", " - ", " * ", " / ", " ? ", " : ") else None
                if cut is not None and len(cont) < cut < WIDTH and \
                        (best is None or depth <= best[0]):
                    best = (depth, cut)
            if best is None:
                break
            self.out.append(text[:best[1]].rstrip())
            text = cont + text[best[1]:].lstrip()
        self.out.append(text + note)

    def check_name(self, name: str, line: int):
        for target, words in _RESERVED.items():
            if name in words:
                raise VslError(f"{self.m.name}:{line}: {name!r} is reserved in {target}",
                               fix="rename it")

    # ---- expressions
    def expr(self, e: Expr, need: int = 0) -> str:
        text, prec = self._expr(e)
        if e.paren or prec < need:
            return f"({text})"
        return text

    def _child(self, parent_op: str, e: Expr, need: int) -> str:
        if self.t == "wgsl" and e.kind == "binary" and not e.paren:
            # WGSL forbids mixing bitwise/shift operators with others, and || with &&, unbracketed
            if parent_op in ("&", "|", "^", "<<", ">>") or {parent_op, e.text} == {"||", "&&"} \
                    or (e.text in ("&", "|", "^") and parent_op != e.text):
                return f"({self._expr(e)[0]})"
        return self.expr(e, need)

    def _expr(self, e: Expr) -> tuple[str, int]:
        t = self.t
        if e.kind == "num":
            return e.text, 13
        if e.kind == "id":
            return e.text, 13
        if e.kind == "member":
            return f"{self.expr(e.args[0], 13)}.{e.text}", 13
        if e.kind == "index":
            return f"{self.expr(e.args[0], 13)}[{self.expr(e.args[1])}]", 13
        if e.kind == "unary":
            return f"{e.text}{self.expr(e.args[0], 12)}", 12
        if e.kind == "binary":
            p = PRECEDENCE[e.text]
            return (f"{self._child(e.text, e.args[0], p)} {e.text} "
                    f"{self._child(e.text, e.args[1], p + 1)}"), p
        if e.kind == "ternary":
            c, a, b = e.args
            if t == "wgsl":
                return f"select({self.expr(b)}, {self.expr(a)}, {self.expr(c)})", 13
            return f"{self.expr(c, 2)} ? {self.expr(a, 1)} : {self.expr(b, 1)}", 1
        if e.kind == "call":
            return self._call(e), 13
        raise VslError(f"{self.m.name}: cannot emit {e.kind}")

    def _call(self, e: Expr) -> str:
        t, name = self.t, e.text
        args = [self.expr(a) for a in e.args]
        if name in _COMPARE:
            if t == "glsl":
                return f"{name}({', '.join(args)})"
            a, b = (self.expr(x, 7) for x in e.args)
            return f"({a} {_COMPARE[name]} {b})"
        if name == "select":      # select(if_false, if_true, bvec): per component
            if t == "glsl":
                return f"mix({', '.join(args)})"
            if t == "hlsl":
                raise VslError(f"{self.m.name}: select() has no HLSL spelling here; "
                               "mark the function #only wgsl glsl")
            return f"select({', '.join(args)})"
        arr = re.fullmatch(r"(\w+)\[(\d+)\]", name)
        if arr:
            if t == "wgsl":
                return f"array<{_type(arr.group(1), t)}, {arr.group(2)}>({', '.join(args)})"
            if t == "hlsl":
                return "{ " + ", ".join(args) + " }"
            return f"{name}({', '.join(args)})"
        if name == "atan" and len(args) == 2 and t != "glsl":
            return f"atan2({', '.join(args)})"
        if t == "hlsl":
            if _is_vector(name) and len(args) == 1:
                return f"(({_type(name, t)})({args[0]}))"   # splat or conversion
            if name in self.structs:
                return f"vb_make_{name}({', '.join(args)})"
            if name in self.uses_ctx:
                args = [f"{self.ctx_name}_ARGS"] + args
        return f"{_RENAME.get(t, {}).get(name, _type(name, t))}({', '.join(args)})"

    # ---- statements
    def stmt(self, s: Stmt, indent: str, header: bool = False) -> str:
        """One simple statement as text (no `;` when ``header``: a for-loop's parts)."""
        t = self.t
        if s.kind == "decl":
            self.check_name(s.name, s.line)
            typ = _type(s.type, t)
            if t == "wgsl":
                kw = "var" if s.mutable else "let"
                code = f"{kw} {s.name}: {typ}" + (f" = {self.expr(s.value)}" if s.value else "")
            else:
                code = f"{typ} {s.name}" + (f" = {self.expr(s.value)}" if s.value else "")
        elif s.kind == "assign":
            code = f"{self.expr(s.target)} {s.op} {self.expr(s.value)}"
        elif s.kind == "incr":
            code = f"{self.expr(s.target)}{s.op}"
        elif s.kind == "expr":
            f = self.funcs.get(s.value.text)
            code = ("_ = " if t == "wgsl" and f is not None and f.type != "void" else "") + \
                self.expr(s.value)
        elif s.kind == "return":
            code = "return" + (f" {self.expr(s.value)}" if s.value is not None else "")
        elif s.kind in ("continue", "break"):
            code = s.kind
        else:
            raise VslError(f"{self.m.name}:{s.line}: {s.kind} inside a for header")
        return code if header else code + ";"

    def cond(self, e: Expr) -> str:
        text = self._expr(e)[0]
        return text

    def block(self, stmts: list, indent: str, end: int):
        for s in stmts:
            self.flush(s.line, indent)
            if s.kind == "if":
                self._if(s, indent)
            elif s.kind == "for":
                head = (f"for ({self.stmt(s.init, indent, True)}; {self.cond(s.value)}; "
                        f"{self.stmt(s.update, indent, True)}) {{")
                self.line(indent, head, self.trailing(s.line, s.line))
                self.block(s.body, indent + "    ", s.end)
                self.out.append(indent + "}")
            else:
                self.line(indent, self.stmt(s, indent), self.trailing(s.line, s.end))
        self.flush(end, indent, gap=False)

    def _if(self, s: Stmt, indent: str, prefix: str = "if"):
        self.line(indent, f"{prefix} ({self.cond(s.value)}) {{", self.trailing(s.line, s.line))
        self.block(s.body, indent + "    ", s.orelse[0].line if s.orelse else s.end)
        if s.op == "elif":
            self._if(s.orelse[0], indent, "} else if")
        elif s.orelse:
            self.out.append(indent + "} else {")
            self.block(s.orelse, indent + "    ", s.end)
            self.out.append(indent + "}")
        else:
            self.out.append(indent + "}")

    # ---- items
    def item(self, it: Item):
        t = self.t
        if it.targets and t not in it.targets:
            if it.kind != "native":   # drop the comments right above it (its doc), keep earlier
                self.flush(self.prev_end + 1, "")
                self.k = max(self.k, next((j for j, (ln, _) in enumerate(self.own)
                                           if ln > it.end), len(self.own)))
            self.prev_end = it.end
            return
        self.prev_end = it.end
        if it.kind == "native":
            self.flush(it.line, "")
            self.out.append(it.text)
            return
        self.flush(it.line, "")
        if it.kind == "extern":
            return
        if it.kind == "struct":
            self._struct(it)
        elif it.kind == "const":
            self._const(it)
        else:
            self._func(it)

    def _struct(self, it: Item):
        t = self.t
        for _, name, line in it.members:
            self.check_name(name, line)
        if t == "glsl" and it.block:
            self.out.append(f"{it.block[0]} uniform {it.name} {{")
        else:
            self.out.append(f"struct {it.name} {{")
        codes = [f"{n}: {_type(ty, t)}," if t == "wgsl" else f"{_type(ty, t)} {n};"
                 for ty, n, _ in it.members]
        col = 4 + max(len(c) for c in codes) + 2
        for (_, _, line), member in zip(it.members, codes):
            self.flush(line, "    ")
            note = self.m.trailing.get(line)
            if not note:
                self.out.append(f"    {member}")
                continue
            self.out.append(f"    {member}".ljust(col) + note)
            # own-line comments right below a member's note continue it, aligned
            nxt = line + 1
            while self.k < len(self.own) and self.own[self.k][0] == nxt:
                self.out.append(" " * col + self.own[self.k][1])
                self.k += 1
                nxt += 1
        self.out.append(f"}} {it.block[1]};" if t == "glsl" and it.block else "};")
        if t == "hlsl":   # HLSL has no struct constructors
            params = ", ".join(f"{_type(ty, t)} {n}" for ty, n, _ in it.members)
            self.out.append(f"{it.name} vb_make_{it.name}({params}) {{")
            self.out.append(f"    {it.name} s;")
            self.out += [f"    s.{n} = {n};" for _, n, _ in it.members]
            self.out += ["    return s;", "}"]

    def _const(self, it: Item):
        t = self.t
        self.check_name(it.name, it.line)
        value = self.expr(it.value)
        note = self.trailing(it.line, it.end)
        if t == "wgsl":
            typ = _type(it.type, t)
            typ = f"array<{typ}, {it.array}>" if it.array else typ
            self.line("", f"const {it.name}: {typ} = {value};", note)
        else:
            arr = f"[{it.array}]" if it.array else ""
            kw = "static const" if t == "hlsl" else "const"
            self.line("", f"{kw} {_type(it.type, t)} {it.name}{arr} = {value};", note)

    def _func(self, it: Item):
        t = self.t
        self.check_name(it.name, it.line)
        for _, n in it.params:
            self.check_name(n, it.line)
        if t == "wgsl":
            params = ", ".join(f"{n}: {_type(ty, t)}" for ty, n in it.params)
            ret = "" if it.type == "void" else f" -> {_type(it.type, t)}"
            head = f"fn {it.name}({params}){ret} {{"
        else:
            params = [f"{_type(ty, t)} {n}" for ty, n in it.params]
            if it.name in self.uses_ctx:
                params = [f"{self.ctx_name}_PARAMS"] + params
            head = f"{_type(it.type, t)} {it.name}({', '.join(params)}) {{"
        self.line("", head)
        self.block(it.body, "    ", it.end)
        self.out.append("}")

    def run(self) -> str:
        for it in self.m.items:
            self.item(it)
        self.flush(10 ** 9, "")
        text = "\n".join(self.out)
        return re.sub(r"\n{3,}", "\n\n", text).strip("\n") + "\n"


def emit(module: Module, target: str) -> str:
    """``module`` as ``target`` source ("wgsl", "glsl" or "hlsl")."""
    if target not in ("wgsl", "glsl", "hlsl"):
        raise VslError(f"VSL target {target!r} is invalid, it must be wgsl, glsl or hlsl "
                       "(JavaScript: vsl.emit_js)")
    return _Emitter(module, target).run()
