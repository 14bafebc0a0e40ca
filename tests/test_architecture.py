"""The package layout docs/architecture.md draws: imports between the packages
of src/contactguard go one way (no cycle), no package reaches into another's
private names, and only the command line and the stages read the root
configuration. Every import counts, including ones inside functions and under
TYPE_CHECKING: a lazy import is still a dependency."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "contactguard"
# modules at the top of src/contactguard that are one package each
ROOT_CONFIG = "config"
ALLOWED_ROOT_CONFIG = {"cli", "stages", ROOT_CONFIG}


def package_of(module: str) -> str:
    """``contactguard.evaluation.metrics`` -> ``evaluation``; ``contactguard.io`` -> ``io``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module imported, names taken from it) for every contactguard import in ``path``."""
    found: list[tuple[str, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.startswith("contactguard.")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith("contactguard"):
            if node.module == "contactguard":  # from contactguard import paths, training
                found += [(f"contactguard.{a.name}", []) for a in node.names]
            else:
                found.append((node.module, [a.name for a in node.names]))
    return found


def source_files() -> dict[str, Path]:
    return {
        ".".join(("contactguard", *p.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__"): p
        for p in SRC.rglob("*.py")
    }


def package_graph() -> dict[tuple[str, str], str]:
    """(importing package, imported package) -> one module import that makes the edge."""
    edges: dict[tuple[str, str], str] = {}
    for module, path in source_files().items():
        mine = package_of(module)
        for target, _ in imports(path):
            theirs = package_of(target)
            if theirs and theirs != mine:
                edges.setdefault((mine, theirs), f"{module} imports {target}")
    return edges


def test_no_import_cycle_between_packages() -> None:
    edges = package_graph()
    assert len(edges) > 10, "the walk over src/ found almost no imports between packages: it read nothing"
    sorter = graphlib.TopologicalSorter()
    for a, b in edges:
        sorter.add(a, b)
    try:
        sorter.prepare()
    except graphlib.CycleError as err:
        cycle = err.args[1]  # [a, ..., a], each depending on the next
        shown = [edges.get((b, a)) or edges[(a, b)] for a, b in zip(cycle, cycle[1:])]
        raise AssertionError("package cycle: " + "; ".join(shown)) from None


# docs/architecture.md's package list, top to bottom: a package imports only
# packages below it
LAYERS = (
    "cli", "stages", "config", "training", "evaluation", "online", "tracking", "tuning", "learners",
    "dataset", "vision", "rig", "recordings", "artifact", "decision", "paths", "io", "errors", "section", "console",
)


def test_imports_go_down_the_documented_layers() -> None:
    edges = package_graph()
    unknown = sorted({p for edge in edges for p in edge} - set(LAYERS))
    assert not unknown, f"packages missing from docs/architecture.md's list: {unknown}"
    upward = [why for (a, b), why in edges.items() if LAYERS.index(a) >= LAYERS.index(b)]
    assert not upward, "imports up the layers: " + "; ".join(upward)


def test_no_private_name_is_imported_across_packages() -> None:
    crossing = []
    for module, path in source_files().items():
        for target, names in imports(path):
            if package_of(target) == package_of(module):
                continue
            private = [n for n in [target.rsplit(".", 1)[-1], *names] if n.startswith("_") and not n.startswith("__")]
            if private:
                crossing.append(f"{module}: {target} {private}")
    assert not crossing, "\n".join(crossing)


def test_only_the_command_line_and_stages_read_the_root_config() -> None:
    readers = {
        module
        for module, path in source_files().items()
        for target, _ in imports(path)
        if target == f"contactguard.{ROOT_CONFIG}" and package_of(module) not in ALLOWED_ROOT_CONFIG
    }
    assert not readers, f"domain packages importing contactguard.config: {sorted(readers)}"


def test_the_graph_sees_a_known_edge() -> None:
    # the walk itself works: the evaluate stage reads the model artifact
    assert ("stages", "artifact") in package_graph()
