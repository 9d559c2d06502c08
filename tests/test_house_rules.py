"""labkit's house rules, read off the source: small modules, imports at the top unless a
comment says why, no import circle, private names kept in their module.

Each rule is a function over source text, tried first on a small example that breaks it, so
a checker that stopped seeing anything would fail here too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "labkit"
#: The most lines a module may have: past this, it holds more than one concept.
MAX_LINES = 500


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of labkit (a package by its ``__init__``)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts).removesuffix(".__init__")] = path
    return out


def _is_import_line(line: str) -> bool:
    s = line.strip()
    return s.startswith(("import ", "from ")) or s.endswith((",", "(")) or s.startswith(")")


def unexplained_local_imports(source: str) -> list[int]:
    """Lines of imports inside a function that carry no reason.

    A reason is a comment on the import's own lines, or a comment line right above the run
    of import lines it belongs to (one comment may explain several imports in a row)."""
    lines = source.splitlines()
    bad = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for sub in ast.walk(node):
            if not isinstance(sub, (ast.Import, ast.ImportFrom)):
                continue
            first, last = sub.lineno - 1, sub.end_lineno
            if any("#" in line for line in lines[first:last]):
                continue
            above = first - 1
            while above >= 0 and _is_import_line(lines[above]):
                above -= 1
            if above < 0 or not lines[above].strip().startswith("#"):
                bad.append(sub.lineno)
    return sorted(set(bad))


def imported_modules(source: str, module: str, is_package: bool, known: set[str]) -> set[str]:
    """The modules of ``known`` that ``module``'s source imports, at any depth of the code.

    ``from labkit.x import y`` counts ``labkit.x.y`` when that is a module, else ``labkit.x``;
    relative imports are resolved against ``module``'s package."""
    package = module if is_package else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        out.update(n for n in names if n in known and n != module)
    # A submodule importing its own package's __init__ is how Python runs it anyway.
    return {n for n in out if not module.startswith(n + ".")}


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The groups of modules that import each other around a loop (strongly connected
    components of more than one module, Tarjan's algorithm), each sorted, smallest first."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(edges.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                group.append(top)
                if top == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return sorted(groups)


def private_names_imported(source: str, known: set[str]) -> list[tuple[int, str]]:
    """``(line, name)`` of every ``from labkit.x import _name`` where ``_name`` is not a module:
    a private name used outside its module."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("labkit"):
            out += [(node.lineno, a.name) for a in node.names
                    if a.name.startswith("_") and f"{node.module}.{a.name}" not in known]
    return out


# -- the checkers catch what they are meant to ---------------------------------------------

def test_the_local_import_rule_sees_a_bare_import_and_accepts_a_reason():
    src = ("def f():\n"
           "    import json\n"
           "    # heavy: matplotlib takes a second\n"
           "    import matplotlib\n"
           "    from matplotlib import (\n"
           "        pyplot,\n"
           "    )\n"
           "    import mediapy  # optional: not on every runtime\n"
           "    x = 1\n"
           "    import os\n")
    assert unexplained_local_imports(src) == [2, 10]


def test_the_circle_finder_sees_a_loop_through_a_function_import():
    known = {"pkg", "pkg.a", "pkg.b", "pkg.c"}
    edges = {
        "pkg.a": imported_modules("from pkg import b\n", "pkg.a", False, known),
        "pkg.b": imported_modules("def f():\n    from pkg.c import thing\n", "pkg.b", False, known),
        "pkg.c": imported_modules("from . import a\nimport pkg\n", "pkg.c", False, known),
        "pkg": imported_modules("from pkg.a import x\n", "pkg", True, known),
    }
    assert edges["pkg.a"] == {"pkg.b"} and edges["pkg.c"] == {"pkg.a"}
    assert circles(edges) == [["pkg.a", "pkg.b", "pkg.c"]]


def test_the_private_name_rule_sees_an_underscore_name_but_not_a_private_module():
    known = {"labkit", "labkit.a", "labkit._kernels"}
    src = "from labkit import _kernels\nfrom labkit.a import public, _secret\nfrom os import _exit\n"
    assert private_names_imported(src, known) == [(2, "_secret")]


# -- the rules, on labkit ------------------------------------------------------------------

@pytest.mark.parametrize("module", sorted(_modules()))
def test_no_module_holds_more_than_one_concept_s_worth_of_lines(module):
    path = _modules()[module]
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{path.relative_to(PACKAGE.parent)} has {n} lines (at most {MAX_LINES}): split it"


def test_imports_inside_functions_say_why():
    bad = []
    for module, path in _modules().items():
        lines = unexplained_local_imports(path.read_text(encoding="utf-8"))
        bad += [f"{path.relative_to(PACKAGE.parent)}:{n}" for n in lines]
    assert not bad, ("imports inside functions with no reason (move them to the top, or say why: heavy, "
                     "optional, order-sensitive):\n" + "\n".join(bad))


def test_labkit_has_no_import_circle():
    mods = _modules()
    known = set(mods)
    edges = {m: imported_modules(p.read_text(encoding="utf-8"), m, p.name == "__init__.py", known)
             for m, p in mods.items()}
    found = circles(edges)
    assert not found, "modules that import each other around a loop:\n" + "\n".join(", ".join(c) for c in found)


def test_private_names_stay_in_their_module():
    known = set(_modules())
    bad = [f"{path.relative_to(PACKAGE.parent)}:{line}: {name}" for path in _modules().values()
           for line, name in private_names_imported(path.read_text(encoding="utf-8"), known)]
    assert not bad, "private names imported from another module (make them public there):\n" + "\n".join(bad)
