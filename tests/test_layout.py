"""The import rule of docs/architecture.md, checked on every import of harness/, sitl/ and aircraft/ (lazy ones
inside functions and the type checker's too), and no import circle anywhere in them.

The packages, top down: harness/, sitl/, aircraft/: a package imports from the ones below it, never
from one above. Inside each, the folders and modules are listed top down (ORDER): a module imports
from its own folder and from those below it, never from one above and never from a sibling of the
same rank (sitl/arducopter/ and sitl/px4/ know nothing of each other); the last rank is the bottom,
whose modules may import each other. harness/ reads sitl/ and aircraft/ only where the architecture
says it does (HARNESS_MAY_IMPORT; harness/benchmarks/ measures their parts in process and may import
any of them). The one exception inside harness/ is config.py (the scenario): every folder reads it,
and it checks SPECs and budgets with flying/.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from tests.support import REPO

ROOT = Path(REPO)
PACKAGES = ("harness", "sitl", "aircraft")        # top down
# each package's folders and top-level modules, top down; a tuple is one rank, the last rank the bottom
ORDER = {
    "harness": [("cli",), ("api",), ("benchmarks",), ("analysis",), ("campaigns",), ("flying",), ("viz",), ("station",),
                ("families",), ("model", "codec", "errors", "paths", "outcome", "__init__")],
    "sitl": [("__main__",), ("cli",), ("forkserver",), ("process",), ("physics_client",), ("mavlink",),
             ("arducopter", "px4"), ("estimator",), ("parameters",), ("control",),
             ("core", "ports", "parent_death", "__init__")],
    "aircraft": [("bridge",), ("links",), ("gate",), ("cli_args",), ("physics",), ("sensors", "vehicle"),
                 ("wind", "geo", "native", "__init__")],
}
EXEMPT = {("harness", "config")}                  # may import anything of its package, and be imported by all
# what harness/ (outside benchmarks/) may import of the packages below it: sitl/ as processes (its
# command line's arguments, the fork server's protocol, the parent-death signal) and for the built-ins'
# parameter tables; aircraft/ for its value types, geodesy, the physics bridge's command line and the
# argument checks they share
HARNESS_MAY_IMPORT = {"sitl.cli", "sitl.forkserver", "sitl.parent_death", "sitl.parameters",
                      "aircraft.geo", "aircraft.wind", "aircraft.cli_args", "aircraft.physics", "aircraft.bridge"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _import_nodes(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every import in a file at any depth, relative ones resolved: `import a.b` is
    (a.b, []), `from a import b, c` is (a, [b, c])."""
    is_pkg = path.name == "__init__.py"
    here = _module_name(path).split(".")
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here if is_pkg else here[:-1]
                base = base[:len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module, [a.name for a in node.names]))
    return [(line, module, names) for line, module, names in out if module.split(".")[0] in PACKAGES]


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted name) of every import in a file: for `from a import b` both a and a.b (b may be a module)."""
    out = []
    for line, module, names in _import_nodes(path):
        out.append((line, module))
        out += [(line, f"{module}.{n}") for n in names]
    return out


def _rank(package: str, parts: list[str]) -> tuple[int, str] | None:
    """(rank, head) of package.<parts...> in ORDER (higher is lower down); None if exempt or unlisted."""
    head = parts[0] if parts else "__init__"
    if (package, head) in EXEMPT:
        return None
    for i, names in enumerate(ORDER[package]):
        if head in names:
            return i, head
    return None


def _sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if "build" not in p.parts)


def test_every_module_is_in_the_order():
    """Each folder and top-level module of the three packages has its place in ORDER (a new one must be given one)."""
    missing = []
    for path in _sources():
        rel = path.relative_to(ROOT).with_suffix("").parts
        if _rank(rel[0], list(rel[1:2])) is None and (rel[0], rel[1]) not in EXEMPT:
            missing.append("/".join(rel))
    assert not missing, "not in tests/test_layout.py ORDER: " + ", ".join(missing)


def test_no_module_imports_from_above_its_own_place():
    wrong = []
    for path in _sources():
        rel = path.relative_to(ROOT).with_suffix("").parts
        package, inner = rel[0], list(rel[1:])
        own = _rank(package, inner[:1])
        for line, name in _imports(path):
            theirs_pkg, *theirs = name.split(".")
            where = f"{'/'.join(rel)}.py:{line} imports {name}"
            if PACKAGES.index(theirs_pkg) < PACKAGES.index(package):
                wrong.append(f"{where} (a package above)")
                continue
            if theirs_pkg != package:
                if package == "harness" and inner[:1] != ["benchmarks"] and len(theirs) >= 1 \
                        and f"{theirs_pkg}.{theirs[0]}" not in HARNESS_MAY_IMPORT and name != theirs_pkg:
                    wrong.append(f"{where} (harness reads {theirs_pkg}/ only where the architecture says)")
                continue
            if own is None or inner == ["cli"] and package == "harness" or not theirs:
                continue                               # harness's config.py and cli.py may import anything
            other = _rank(package, theirs[:1])
            if other is None:
                continue
            bottom = len(ORDER[package]) - 1
            if other[0] < own[0]:
                wrong.append(f"{where} (from above)")
            elif other[0] == own[0] and other[1] != own[1] and own[0] != bottom:
                wrong.append(f"{where} (a sibling)")
    assert not wrong, "imports against the rule:\n" + "\n".join(sorted(set(wrong)))


def _graph() -> dict[str, set[str]]:
    """module -> the modules of the three packages it imports: `from a import b` imports a.b where that is a
    module, else a (a name a's __init__ defines)."""
    modules = {_module_name(p): p for p in _sources()}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for m, path in modules.items():
        for _, module, names in _import_nodes(path):
            targets = [f"{module}.{n}" if f"{module}.{n}" in modules else module for n in names] or [module]
            graph[m].update(t for t in targets if t in modules and t != m)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    """No two modules of harness/, sitl/ and aircraft/ import each other, directly or round about (every
    import counts: lazy ones and those only the type checker reads)."""
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_checking_a_spec_loads_no_flight_stack():
    """The built-ins' parameter tables (what the harness's SPEC check reads) import no flight stack."""
    code = ("import sys; from sitl.parameters import table; table('arducopter'); table('px4'); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'sitl'))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert eval(r.stdout) == ["sitl", "sitl.arducopter", "sitl.arducopter.params", "sitl.core", "sitl.parameters",
                              "sitl.px4", "sitl.px4.params"]
