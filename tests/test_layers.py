"""The shape of the house: packages import only downward, and no module imports itself round a cycle.

Every module's imports are read with `ast` (nothing is executed), imports inside functions
included: a cycle hidden in a function body is still a cycle. The layer order is the one in
docs/ARCHITECTURE.md; packages on one layer may not import each other either.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "fva_blender"

# Lowest first. A package may import its own layer's modules only from inside itself.
LAYERS: list[tuple[str, ...]] = [
    ("errors",),
    ("core",),
    ("io",),
    ("retarget",),
    ("synth", "friendliness", "behavior"),
    ("sim", "study"),
    ("blender",),
    ("stimuli", "live"),
    ("cli",),
]
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def module_name(path: Path, root: Path = PKG) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules(root: Path = PKG) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def imports_of(path: Path, name: str, known: set[str], text: str | None = None) -> list[tuple[str, int]]:
    """(imported fva_blender module, line) for every import in the file (or ``text`` given for
    it), at any depth."""
    text = path.read_text(encoding="utf-8") if text is None else text
    tree = ast.parse(text, filename=str(path))
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found: list[tuple[str, int]] = []

    def add(target: str, line: int) -> None:
        # `from pkg import mod` names a module when pkg.mod is one; else it names pkg's attribute.
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            found.append((target, line))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "fva_blender":
                    add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(here[: len(here) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "fva_blender":
                continue
            for alias in node.names:
                add(f"{mod}.{alias.name}", node.lineno)
    return found


def import_graph(root: Path = PKG) -> tuple[dict[str, Path], dict[str, list[tuple[str, int]]]]:
    mods = all_modules(root)
    known = set(mods)
    return mods, {m: imports_of(p, m, known) for m, p in mods.items()}


def package_of(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None      # None: the fva_blender package itself


def layer_violations(mods, graph) -> list[str]:
    bad = []
    for mod, edges in graph.items():
        src = package_of(mod)
        for target, line in edges:
            dst = package_of(target)
            if src is None or dst is None or src == dst:
                continue                  # fva_blender/__init__ (version) is below everything
            if src not in RANK or dst not in RANK:
                bad.append(f"{mods[mod]}:{line}: package {src or dst!r} has no layer "
                           "(add it to LAYERS and docs/ARCHITECTURE.md)")
            elif RANK[dst] >= RANK[src]:
                bad.append(f"{mods[mod]}:{line}: {src}/ imports {mods[target]} "
                           f"({dst}/ is {'on the same layer' if RANK[dst] == RANK[src] else 'above'})")
    return bad


def cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        work = [(v, iter(t for t, _ in graph.get(v, ())))]
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on.add(v)
        while work:
            node, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(t for t, _ in graph.get(w, ()))))
                    break
                if w in on:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def describe_cycle(comp: list[str], mods, graph) -> str:
    inside = set(comp)
    arrows = sorted({f"{mods[m]}:{line} -> {t}"
              for m in comp for t, line in graph[m] if t in inside})
    return "import cycle among " + ", ".join(comp) + ":\n    " + "\n    ".join(arrows)


def test_every_package_has_a_layer():
    packages = {p.name for p in PKG.iterdir() if (p / "__init__.py").is_file()}
    packages |= {p.stem for p in PKG.glob("*.py") if p.name != "__init__.py"}
    assert packages <= set(RANK), f"packages without a layer: {sorted(packages - set(RANK))}"


@pytest.fixture(scope="module")
def tree():
    return import_graph()


def test_imports_only_look_down(tree):
    mods, graph = tree
    bad = layer_violations(mods, graph)
    assert not bad, "imports from a lower layer into a higher one:\n" + "\n".join(bad)


def test_no_import_cycles(tree):
    mods, graph = tree
    found = cycles(graph)
    assert not found, "\n".join(describe_cycle(c, mods, graph) for c in found)


# The checker itself must be able to fail: the arrows that issue 20 removed, written back into
# their module's text (the rest of the tree as it is), are each caught and named.
@pytest.mark.parametrize("rel, line, kind", [
    ("sim/pipeline.py", "from fva_blender.blender.scenario_job import render_scenario", "layer"),
    ("retarget/maps.py", "from fva_blender.retarget.automap import infer_map", "cycle"),
    ("retarget/stature.py", "from fva_blender.retarget.solve import retarget", "cycle"),
    ("sim/scenario.py", "from fva_blender.sim.validate import validate", "cycle"),
    ("sim/geometry.py", "from fva_blender.sim.simulate import simulate", "cycle"),
    ("core/motion.py", "from fva_blender.io.bvh import read_bvh", "layer"),
    ("study/bundle.py", "from fva_blender.sim.load import load_scenario", "layer"),
])
def test_the_checker_catches_a_bad_arrow(tree, rel, line, kind):
    mods, graph = tree
    name = "fva_blender." + rel[:-3].replace("/", ".")
    text = mods[name].read_text(encoding="utf-8") + f"\n\ndef _injected():\n    {line}\n"
    graph = dict(graph, **{name: imports_of(mods[name], name, set(mods), text)})
    if kind == "layer":
        bad = layer_violations(mods, graph)
        assert any(rel in b for b in bad), bad
    else:
        assert any(name in c for c in cycles(graph)), cycles(graph)
