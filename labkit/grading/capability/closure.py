"""The student's code that a grade is computed from: the closure of what the tests use.

A notebook is a sequence of top-level statements. The grade depends on the names the
instructor's test cells use (``squares``, ``"fk_6r_poe"``, ``P2_FRAME``) as they stand at
the end of the notebook, so :func:`extract` keeps exactly the statements those names need:

* for each such name, the **last** statement that binds it (an assignment, ``def``,
  ``class``, ``import``, or a compound statement that binds it);
* for each kept statement, what it needs **now** (names it reads while it runs: the
  right-hand side, decorators, default values, class bodies), bound by an earlier statement;
  and what its functions need **later**, when called (their global names), as they stand
  at the end of the notebook;
* statements that change a kept value in place by assignment (``table[k] = ...``,
  ``obj.x = ...``) after it is bound.

Everything else is left out: plots, prints, calls made for their effect (``lst.append(...)``),
and code no graded name depends on — an unreferenced class, a stray import. IPython magics
and shell escapes (``%pip``, ``!ls``) are not Python: they are dropped and reported.
:class:`Closure` holds the kept statements cell by cell, the exact code a student and an
instructor can read (:meth:`Closure.text`), and what was dropped.

Names are read with :mod:`symtable`, the compiler's own scope analysis, so what counts as
a global of a function is what Python itself decides.
"""

from __future__ import annotations

import ast
import symtable
from dataclasses import dataclass, field

__all__ = ["Closure", "Chunk", "extract", "test_names", "as_python", "MAGIC_NOTE"]

MAGIC_NOTE = "IPython magics and shell escapes are not Python; graded code runs without them"
#: Comprehensions run where they stand; every other function scope runs when called.
_INLINE = {"listcomp", "setcomp", "dictcomp", "genexpr"}


@dataclass
class Chunk:
    """The kept statements of one cell: ``label`` (e.g. ``"cell 5"``), its Python source (magics
    turned into calls, as IPython would), and the indices of its kept top-level statements."""

    label: str
    cell: int
    source: str
    keep: list[int]
    lines: list[tuple[int, int]] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"label": self.label, "source": self.source, "keep": list(self.keep)}


@dataclass
class Closure:
    """What :func:`extract` kept: ``chunks`` in notebook order; ``roots`` the names asked for
    that some statement binds; ``names`` every name the cells bind; ``dropped`` notes on left-out
    magics and cells that are not Python (cell index, line, text)."""

    chunks: list[Chunk] = field(default_factory=list)
    roots: list[str] = field(default_factory=list)
    dropped: list[dict] = field(default_factory=list)
    names: list[str] = field(default_factory=list)

    def text(self) -> str:
        """The kept code, cell by cell, as the grader runs it."""
        parts = []
        for ch in self.chunks:
            src = ch.source.splitlines()
            body = "\n".join("\n".join(src[a - 1:b]) for a, b in ch.lines)
            parts.append(f"# --- {ch.label}\n{body}")
        return "\n\n".join(parts) + ("\n" if parts else "")

    def to_json(self) -> list[dict]:
        return [c.to_json() for c in self.chunks]


@dataclass
class _Stmt:
    chunk: int
    index: int
    node: ast.stmt
    binds: set[str]
    now: set[str]
    later: set[str]
    mutates: set[str]


def as_python(source: str) -> str:
    try:
        # optional and heavy (~75 ms): IPython turns magics into calls, as the kernel would
        from IPython.core.inputtransformer2 import TransformerManager
    except ImportError:  # pragma: no cover - IPython comes with the notebook extra
        return source
    try:
        return TransformerManager().transform_cell(source)
    except Exception:  # noqa: BLE001 - a cell IPython cannot read is not Python either
        return source


_MAGICS = {"run_line_magic", "run_cell_magic", "system", "getoutput", "magic"}


def _is_magic(node: ast.AST) -> bool:
    """Whether a statement is what IPython makes of a magic or a shell escape (``%pip ...``,
    ``!ls``, ``x = !ls``): a call of ``get_ipython().run_line_magic`` and its kin, at its top."""
    value = node.value if isinstance(node, (ast.Expr, ast.Assign)) else None
    return (isinstance(value, ast.Call) and isinstance(value.func, ast.Attribute) and value.func.attr in _MAGICS
            and isinstance(value.func.value, ast.Call) and isinstance(value.func.value.func, ast.Name)
            and value.func.value.func.id == "get_ipython")


def _scopes(code: str) -> tuple[set[str], set[str], set[str]]:
    """(bound, read now, read later) module-level names of one statement, by the compiler."""
    top = symtable.symtable(code, "<statement>", "exec")
    binds = {s.get_name() for s in top.get_symbols() if s.is_assigned() or s.is_imported()}
    now = {s.get_name() for s in top.get_symbols() if s.is_referenced()}
    later: set[str] = set()

    def walk(table, deferred: bool):
        for child in table.get_children():
            d = deferred or (child.get_type() == "function" and child.get_name() not in _INLINE)
            for s in child.get_symbols():
                if s.is_global() and (s.is_referenced() or s.is_assigned()):
                    (later if d else now).add(s.get_name())
                if s.is_declared_global() and s.is_assigned():
                    binds.add(s.get_name())
            walk(child, d)

    walk(top, False)
    return binds, now, later


def _mutated(node: ast.stmt) -> set[str]:
    """Module-level names whose value a statement changes in place (``x[0] = ..``, ``x.a = ..``)."""
    out: set[str] = set()
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(n, (ast.Subscript, ast.Attribute)) and isinstance(n.ctx, (ast.Store, ast.Del)):
            base = n.value
            while isinstance(base, (ast.Subscript, ast.Attribute)):
                base = base.value
            if isinstance(base, ast.Name):
                out.add(base.id)
        stack.extend(ast.iter_child_nodes(n))
    return out


def test_names(sources: list[str]) -> set[str]:
    """Every identifier the test cells mention: names they read, and strings that are
    identifiers (a check names its function as a string: ``check_pose("fk_6r_poe", ...)``)."""
    names: set[str] = set()
    for src in sources:
        try:
            tree = ast.parse(as_python(src))
        except (SyntaxError, ValueError, RecursionError, MemoryError):
            continue
        for n in ast.walk(tree):
            if isinstance(n, ast.Name):
                names.add(n.id)
            elif isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.isidentifier():
                names.add(n.value)
    return names


def extract(cells: list[tuple[int, str]], roots: set[str]) -> Closure:
    """The closure of ``roots`` over ``cells`` (``(cell index, source)`` in notebook order:
    the course's setup and the student's cells, never the tests). See the module docstring."""
    out = Closure()
    stmts: list[_Stmt] = []
    chunks: list[Chunk] = []
    for cell, raw in cells:
        src = as_python(raw)
        try:
            tree = ast.parse(src)
        except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
            out.dropped.append({"cell": cell, "line": getattr(exc, "lineno", None),
                                "what": f"not Python ({type(exc).__name__}): none of this cell runs"})
            continue
        chunk = Chunk(f"cell {cell + 1}", cell, src, [])
        for k, node in enumerate(tree.body):
            if _is_magic(node):
                line = (raw.splitlines() or [""])[min(node.lineno, len(raw.splitlines()) or 1) - 1]
                out.dropped.append({"cell": cell, "line": node.lineno, "what": line.strip()[:200]})
                continue
            try:
                binds, now, later = _scopes(ast.unparse(node))
            except (SyntaxError, ValueError, RecursionError, MemoryError):
                # a statement too deep for the compiler's analysis binds nothing the grade can use
                binds, now, later = set(), set(), set()
            stmts.append(_Stmt(len(chunks), k, node, binds, now, later, _mutated(node)))
        chunks.append(chunk)
    bound_by: dict[str, list[int]] = {}
    mutators: dict[str, list[int]] = {}
    for i, s in enumerate(stmts):
        for name in s.binds:
            bound_by.setdefault(name, []).append(i)
        for name in s.mutates - s.binds:
            mutators.setdefault(name, []).append(i)
    out.names = sorted(bound_by)

    def last(name: str, before: int | None = None) -> int | None:
        for i in reversed(bound_by.get(name, [])):
            if before is None or i < before:
                return i
        return None

    kept: set[int] = set()
    todo = []
    for name in sorted(roots):
        i = last(name)
        if i is None:
            continue
        out.roots.append(name)
        todo.append(i)
    while todo:
        i = todo.pop()
        if i in kept:
            continue
        kept.add(i)
        s = stmts[i]
        todo += [j for j in (last(n, before=i) for n in s.now) if j is not None]
        todo += [j for j in (last(n) for n in s.later) if j is not None]
        for name in s.binds:
            nxt = next((j for j in bound_by[name] if j > i), len(stmts))
            todo += [j for j in mutators.get(name, []) if i < j < nxt]
    for i in sorted(kept):
        s = stmts[i]
        chunk = chunks[s.chunk]
        chunk.keep.append(s.index)
        start = min([s.node.lineno] + [d.lineno for d in getattr(s.node, "decorator_list", [])])
        chunk.lines.append((start, s.node.end_lineno or s.node.lineno))
    out.chunks = [c for c in chunks if c.keep]
    return out
