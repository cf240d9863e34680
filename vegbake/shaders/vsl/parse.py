"""Lexer and parser of VSL, the one source of vegbake's shader maths (docs/shaders.md).

VSL is a strict subset of GLSL 4.50 (explicit types, C syntax) plus four directives, chosen so
that every construct has one meaning in WGSL, GLSL and HLSL:

* ``#target wgsl glsl`` ... ``#end``: text copied verbatim into the named targets only (the
  bindings, the resource fetches: what differs by design);
* ``#context NAME ident ...``: global resources that HLSL passes as function parameters (the
  functions that use them, directly or through a call, take ``NAME_PARAMS`` first, their
  calls pass ``NAME_ARGS``; the HLSL ``#target`` block defines both macros);
* ``#only wgsl glsl`` before a function, struct or constant: emitted for those targets only;
* ``#glsl_block LAYOUT INSTANCE`` before a struct: in GLSL the struct is a uniform block
  ``LAYOUT uniform Name { ... } INSTANCE;``.

Not accepted (a :class:`VslError` names the line): ``out``/``inout`` parameters (return a
struct), assignment to parameters, statements without braces, ``while``, ``switch``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .. import ShaderError

__all__ = ["VslError", "parse", "Module"]


class VslError(ShaderError):
    """A VSL source is malformed or uses a construct that does not translate."""


# ------------------------------------------------------------------ lexer
_TOKEN = re.compile(r"""
    (?P<ws>[ \t]+)
  | (?P<nl>\n)
  | (?P<comment>//[^\n]*)
  | (?P<tmpl>\{\{\s*[A-Za-z_]\w*\s*\}\}u?)
  | (?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?[uf]?)
  | (?P<id>[A-Za-z_]\w*)
  | (?P<op>\+\+|--|\+=|-=|\*=|/=|==|!=|<=|>=|&&|\|\||<<|>>|[-+*/%<>=!&|^~?:;,.(){}\[\]])
""", re.X)


@dataclass
class Tok:
    kind: str
    text: str
    line: int


def lex(text: str, name: str) -> tuple[list[Tok], dict[int, str], list[tuple[int, str]]]:
    """Tokens, trailing comments by line, and own-line comments ``(line, text)``."""
    toks: list[Tok] = []
    trailing: dict[int, str] = {}
    own: list[tuple[int, str]] = []
    line, pos, code_on_line = 1, 0, False
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise VslError(f"{name}:{line}: unexpected character {text[pos]!r}")
        kind, s = m.lastgroup, m.group()
        pos = m.end()
        if kind == "nl":
            line, code_on_line = line + 1, False
        elif kind == "comment":
            if code_on_line:
                trailing[line] = s
            else:
                own.append((line, s))
        elif kind != "ws":
            toks.append(Tok(kind, s, line))
            code_on_line = True
    toks.append(Tok("eof", "", line))
    return toks, trailing, own


# ------------------------------------------------------------------ AST
@dataclass
class Expr:
    kind: str            # num, id, call, member, index, unary, binary, ternary
    args: list = field(default_factory=list)
    text: str = ""       # literal / identifier / operator / member name
    paren: bool = False  # written in parentheses in the source


@dataclass
class Stmt:
    kind: str            # decl, assign, incr, if, for, return, continue, break, expr
    line: int
    end: int = 0
    type: str = ""
    name: str = ""
    op: str = ""
    target: Expr | None = None
    value: Expr | None = None
    body: list = field(default_factory=list)
    orelse: list = field(default_factory=list)
    init: "Stmt | None" = None
    update: "Stmt | None" = None
    mutable: bool = False


@dataclass
class Item:
    kind: str            # native, struct, const, func, extern
    line: int
    end: int = 0
    name: str = ""
    type: str = ""
    targets: tuple = ()  # empty: every target
    text: str = ""       # native text
    params: list = field(default_factory=list)     # [(type, name)]
    members: list = field(default_factory=list)    # [(type, name, line)]
    body: list = field(default_factory=list)
    value: Expr | None = None
    array: str = ""      # const arrays: the length
    block: tuple = ()    # (layout, instance) for #glsl_block structs


@dataclass
class Module:
    name: str
    items: list
    trailing: dict
    own: list
    contexts: dict       # context name -> its identifiers, in parameter order
    blank: set = field(default_factory=set)        # source lines that are empty
    directive: set = field(default_factory=set)    # source lines holding a directive


TARGETS = ("wgsl", "glsl", "hlsl", "js")
_BINARY = [("||",), ("&&",), ("|",), ("^",), ("&",), ("==", "!="), ("<", ">", "<=", ">="),
           ("<<", ">>"), ("+", "-"), ("*", "/", "%")]
PRECEDENCE = {op: i + 2 for i, ops in enumerate(_BINARY) for op in ops}   # ternary = 1


class _Parser:
    def __init__(self, toks, name):
        self.toks, self.i, self.name = toks, 0, name

    def peek(self, k=0) -> Tok:
        return self.toks[min(self.i + k, len(self.toks) - 1)]

    def error(self, msg, tok=None):
        tok = tok or self.peek()
        raise VslError(f"{self.name}:{tok.line}: {msg} (at {tok.text or 'end of file'!r})",
                       fix="VSL is the GLSL subset of docs/shaders.md, 'One source'")

    def take(self, text=None, kind=None) -> Tok:
        t = self.peek()
        if (text is not None and t.text != text) or (kind is not None and t.kind != kind):
            self.error(f"expected {text or kind}")
        self.i += 1
        return t

    def accept(self, text) -> bool:
        if self.peek().text == text and self.peek().kind == "op":
            self.i += 1
            return True
        return False

    def ident(self) -> str:
        return self.take(kind="id").text

    # ---- expressions
    def expr(self) -> Expr:
        cond = self.binary(2)
        if self.accept("?"):
            a = self.expr()
            self.take(":")
            b = self.expr()
            return Expr("ternary", [cond, a, b])
        return cond

    def binary(self, level) -> Expr:
        if level > max(PRECEDENCE.values()):
            return self.unary()
        left = self.binary(level + 1)
        while self.peek().kind == "op" and PRECEDENCE.get(self.peek().text) == level:
            op = self.take().text
            left = Expr("binary", [left, self.binary(level + 1)], op)
        return left

    def unary(self) -> Expr:
        if self.peek().kind == "op" and self.peek().text in ("-", "!", "~", "+"):
            op = self.take().text
            return Expr("unary", [self.unary()], op)
        return self.postfix(self.primary())

    def primary(self) -> Expr:
        t = self.peek()
        if t.kind in ("num", "tmpl"):
            self.i += 1
            return Expr("num", text=t.text)
        if t.kind == "id":
            self.i += 1
            if self.peek().text == "[" and self.peek(1).kind == "num" and self.peek(2).text == "]" \
                    and self.peek(3).text == "(":       # array constructor vec2[6](...)
                n = self.peek(1).text
                self.i += 3
                return Expr("call", self.call_args(), f"{t.text}[{n}]")
            if self.peek().text == "(":
                return Expr("call", self.call_args(), t.text)
            return Expr("id", text=t.text)
        if self.accept("("):
            e = self.expr()
            self.take(")")
            e.paren = True
            return e
        self.error("expected an expression")

    def call_args(self) -> list:
        self.take("(")
        args = []
        if not self.accept(")"):
            args.append(self.expr())
            while self.accept(","):
                args.append(self.expr())
            self.take(")")
        return args

    def postfix(self, e: Expr) -> Expr:
        while True:
            if self.accept("."):
                e = Expr("member", [e], self.ident())
            elif self.accept("["):
                idx = self.expr()
                self.take("]")
                e = Expr("index", [e, idx])
            else:
                return e

    # ---- statements
    def block(self) -> list:
        self.take("{")
        out = []
        while not self.accept("}"):
            out.append(self.statement())
        return out

    def is_decl(self) -> bool:
        return (self.peek().kind == "id" and self.peek(1).kind == "id"
                and self.peek(2).text in ("=", ";"))

    def simple(self, line) -> Stmt:
        """A declaration, assignment, increment or call (no trailing `;`)."""
        if self.is_decl():
            typ, name = self.ident(), self.ident()
            value = self.expr() if self.accept("=") else None
            return Stmt("decl", line, type=typ, name=name, value=value)
        target = self.expr()
        t = self.peek()
        if t.text in ("=", "+=", "-=", "*=", "/="):
            self.i += 1
            return Stmt("assign", line, op=t.text, target=target, value=self.expr())
        if t.text in ("++", "--"):
            self.i += 1
            return Stmt("incr", line, op=t.text, target=target)
        if target.kind != "call":
            self.error("expected an assignment or a call")
        return Stmt("expr", line, value=target)

    def statement(self) -> Stmt:
        t = self.peek()
        line = t.line
        if t.text == "if" and t.kind == "id":
            self.i += 1
            self.take("(")
            cond = self.expr()
            self.take(")")
            if self.peek().text != "{":
                self.error("an `if` body needs braces")
            s = Stmt("if", line, value=cond, body=self.block())
            if self.peek().text == "else":
                self.i += 1
                if self.peek().text == "if":
                    s.op, s.orelse = "elif", [self.statement()]
                else:
                    s.orelse = self.block()
        elif t.text == "for" and t.kind == "id":
            self.i += 1
            self.take("(")
            init = self.simple(line)
            self.take(";")
            cond = self.expr()
            self.take(";")
            update = self.simple(line)
            self.take(")")
            if self.peek().text != "{":
                self.error("a `for` body needs braces")
            s = Stmt("for", line, init=init, value=cond, update=update, body=self.block())
        elif t.text == "return" and t.kind == "id":
            self.i += 1
            s = Stmt("return", line, value=None if self.peek().text == ";" else self.expr())
            self.take(";")
        elif t.text in ("continue", "break") and t.kind == "id":
            self.i += 1
            s = Stmt(t.text, line)
            self.take(";")
        elif t.text in ("while", "switch", "do", "discard"):
            self.error(f"`{t.text}` is not VSL")
        else:
            s = self.simple(line)
            self.take(";")
        s.end = self.toks[self.i - 1].line
        return s


def _assigned(stmts, out: set):
    for s in stmts:
        if s.kind in ("assign", "incr"):
            root = s.target
            while root.kind in ("member", "index"):
                root = root.args[0]
            out.add(root.text)
        for sub in (s.body, s.orelse, [x for x in (s.init, s.update) if x]):
            _assigned(sub, out)


def _mark_mutable(stmts, assigned):
    for s in stmts:
        if s.kind == "decl":
            s.mutable = s.name in assigned or s.value is None
        for sub in (s.body, s.orelse, [x for x in (s.init, s.update) if x]):
            _mark_mutable(sub, assigned)


def parse(text: str, name: str = "<vsl>") -> Module:
    """Parse VSL ``text`` (see the module docstring)."""
    # directives and verbatim blocks are cut out first, leaving blank lines (line numbers kept)
    lines = text.split("\n")
    natives, pending, contexts = [], {}, {}
    code = []
    i = 0
    while i < len(lines):
        s = lines[i].strip()
        if s.startswith("#target"):
            targets = tuple(s.split()[1:])
            bad = [t for t in targets if t not in TARGETS] or ([] if targets else ["(none)"])
            if bad:
                raise VslError(f"{name}:{i + 1}: #target names {bad[0]!r}, not one of {TARGETS}")
            start = i
            body = []
            i += 1
            while i < len(lines) and lines[i].strip() != "#end":
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise VslError(f"{name}:{start + 1}: #target block without #end")
            natives.append(Item("native", start + 1, i + 1, targets=targets,
                                text="\n".join(body)))
            code += [""] * (i - start + 1)
        elif s.startswith("#context"):
            parts = s.split()
            if len(parts) < 3:
                raise VslError(f"{name}:{i + 1}: #context NAME ident... expected")
            contexts[parts[1]] = parts[2:]
            code.append("")
        elif s.startswith("#only"):
            pending.setdefault(i + 1, {})["targets"] = tuple(s.split()[1:])
            code.append("")
        elif s.startswith("#glsl_block"):
            m = re.match(r"#glsl_block\s+(layout\(.*\))\s+(\w+)\s*$", s)
            if not m:
                raise VslError(f"{name}:{i + 1}: #glsl_block layout(...) INSTANCE expected")
            pending.setdefault(i + 1, {})["block"] = (m.group(1), m.group(2))
            code.append("")
        elif s.startswith("#"):
            raise VslError(f"{name}:{i + 1}: unknown directive {s.split()[0]!r}")
        else:
            code.append(lines[i])
        i += 1
    toks, trailing, own = lex("\n".join(code), name)
    p = _Parser(toks, name)
    items = []
    while p.peek().kind != "eof":
        start = p.peek().line
        attrs = {}
        for ln in sorted(pending):
            if ln < start:
                attrs.update(pending.pop(ln))
        items.append(_item(p, start, attrs))
        items[-1].end = p.toks[p.i - 1].line
    for n in natives:   # verbatim blocks go where they stood
        k = next((j for j, it in enumerate(items) if it.line > n.line), len(items))
        items.insert(k, n)
    blank = {j + 1 for j, ln in enumerate(lines) if not ln.strip()}
    directive = {j + 1 for j, ln in enumerate(lines) if ln.strip().startswith(("#only", "#glsl_block", "#context"))}
    return Module(name, items, trailing, own, contexts, blank, directive)


def _item(p: _Parser, start: int, attrs: dict) -> Item:
    targets = attrs.get("targets", ())
    t = p.peek()
    if t.text == "struct":
        p.i += 1
        it = Item("struct", start, name=p.ident(), targets=targets, block=attrs.get("block", ()))
        p.take("{")
        while not p.accept("}"):
            line = p.peek().line
            typ, name = p.ident(), p.ident()
            p.take(";")
            it.members.append((typ, name, line))
        p.take(";")
        return it
    if t.text == "const":
        p.i += 1
        typ, name = p.ident(), p.ident()
        it = Item("const", start, name=name, type=typ, targets=targets)
        if p.accept("["):
            it.array = p.take(kind="num").text
            p.take("]")
        p.take("=")
        it.value = p.expr()
        p.take(";")
        return it
    extern = t.text == "extern"
    if extern:
        p.i += 1
    typ, name = p.ident(), p.ident()
    it = Item("extern" if extern else "func", start, name=name, type=typ, targets=targets)
    p.take("(")
    if not p.accept(")"):
        while True:
            if p.peek().text in ("out", "inout", "in"):
                p.error("in/out parameters are not VSL: return a struct")
            it.params.append((p.ident(), p.ident()))
            if p.accept(")"):
                break
            p.take(",")
    if extern:
        p.take(";")
        return it
    it.body = p.block()
    assigned: set = set()
    _assigned(it.body, assigned)
    hit = assigned & {n for _, n in it.params}
    if hit:
        p.error(f"function {name} assigns its parameter {sorted(hit)[0]!r} (WGSL cannot): "
                "copy it into a local first")
    _mark_mutable(it.body, assigned)
    return it
