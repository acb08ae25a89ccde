"""The import graph of ``runner/`` and ``stages/``, read from the syntax tree (nothing imported).

Rules (docs/architecture.md, README "Layout"):
    * no import cycle, counting every import statement (module level, inside functions and
      under ``TYPE_CHECKING``: a lazy import still ties the two modules together);
    * ``runner/`` (the engine) imports nothing from ``stages/``;
    * a stage family is a package ``stages/<family>/`` other than the shared ones
      (:data:`SHARED`); everything inside it is private to it. A module may import its own
      family, the shared packages and the top-level ``stages/*.py`` modules, never another
      family. Shared code imports shared code only.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("runner", "stages")

#: Packages under stages/ that hold domain code shared by every stage family.
SHARED = frozenset({"motion", "robot", "rosio"})


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imported(path: Path, modules: dict[str, Path]) -> set[str]:
    """Project modules named by the import statements of one file."""
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # ``from pkg import sub`` names the submodule when one exists
            names = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names
            ]
        else:
            continue
        for name in names:
            while name and name not in modules:  # ``import a.b.c`` of a function name
                name = name.rpartition(".")[0]
            if name and name != me:
                out.add(name)
    return out


@cache
def graph() -> dict[str, set[str]]:
    modules = project_modules()
    return {m: imported(p, modules) for m, p in modules.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str]:
    """One cycle as a list of modules (first == last), or [] (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for start in sorted(edges):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(edges[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(edges.get(nxt, ())))))
                path.append(nxt)
    return []


#: Top-level modules ``stages/*.py``: shared artifacts and tables.
TOP_LEVEL = frozenset(f"stages.{p.stem}" for p in (ROOT / "stages").glob("*.py"))


def home(module: str) -> str:
    """'engine', 'shared' or the stage family a module belongs to."""
    parts = module.split(".")
    if parts[0] == "runner":
        return "engine"
    if len(parts) == 1 or parts[1] in SHARED or module in TOP_LEVEL:
        return "shared"
    return parts[1]


def violations(edges: dict[str, set[str]]) -> list[str]:
    bad = []
    for src, targets in sorted(edges.items()):
        h = home(src)
        for dst in sorted(targets):
            hd = home(dst)
            if h == "engine" and hd != "engine":
                bad.append(f"{src} -> {dst}: the engine must not import stages")
            elif h == "shared" and hd not in ("shared", "engine"):
                bad.append(f"{src} -> {dst}: shared code imports the private {hd!r} family")
            elif h not in ("engine", "shared") and hd not in (h, "shared", "engine"):
                bad.append(f"{src} -> {dst}: family {h!r} imports family {hd!r}'s private module")
    return bad


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_no_stage_imports_another_family_and_the_engine_knows_no_stage():
    assert violations(graph()) == []


def test_the_checks_catch_what_they_guard():
    """The rules fire on a made-up graph: a cycle, an engine import, a cross-family import."""
    fake = {
        "stages.a.x": {"stages.a.y"},
        "stages.a.y": {"stages.a.x", "stages.b.z", "stages.motion.m"},
        "stages.b.z": set(),
        "stages.motion.m": {"stages.b.z"},
        "runner.cli": {"stages.motion.m"},
    }
    assert find_cycle(fake) == ["stages.a.x", "stages.a.y", "stages.a.x"]
    assert violations(fake) == [
        "runner.cli -> stages.motion.m: the engine must not import stages",
        "stages.a.y -> stages.b.z: family 'a' imports family 'b''s private module",
        "stages.motion.m -> stages.b.z: shared code imports the private 'b' family",
    ]
    assert "stages.motion.motion" in graph()["stages.motion"]  # the parser sees real imports
