"""dvc.yaml's code dependencies are the code a stage runs: every contactguard
module that ``contactguard stage NAME`` imports, directly or through other
modules, lies under one of the stage's ``deps`` (so editing it reruns the
stage), and the tune table depends on the tune report of every library."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
# get_learner / build import the learner module named by the library
# (learners/__init__.py), which no import statement shows: using them means
# running any of the learner modules.
LEARNER_REGISTRY = ("contactguard.learners", {"build", "get_learner"})


def module_file(module: str) -> Path | None:
    base = SRC.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


def imported_modules(path: Path) -> set[str]:
    """Every contactguard module ``path`` imports (at any depth in the file), with
    the packages whose ``__init__`` Python runs on the way."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # "from pkg import name": name may be a submodule
            names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            package, functions = LEARNER_REGISTRY
            if node.module == package and functions & {a.name for a in node.names}:
                names += [f"{package}.{p.stem}" for p in module_file(package).parent.glob("*.py")]  # type: ignore[union-attr]
        for name in names:
            if not name.startswith("contactguard"):
                continue
            parts = name.split(".")
            found |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)}
    return {m for m in found if module_file(m) is not None}


def required_files(entry: str) -> set[Path]:
    """The source files ``entry`` runs: its transitive contactguard imports."""
    seen: set[str] = set()
    todo = [entry]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        path = module_file(module)
        assert path is not None, module
        todo += imported_modules(path) - seen
    files = {module_file(m) for m in seen}
    # a package __init__ holding only its docstring runs no code
    return {f.relative_to(ROOT) for f in files if f is not None and not _docstring_only(f)}


def _docstring_only(path: Path) -> bool:
    body = ast.parse(path.read_text()).body
    return all(isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) for n in body)


def stage_modules(dvc: dict) -> dict[str, str]:
    """dvc.yaml stage -> the module its command runs (``contactguard stage NAME``)."""
    out = {}
    for name, stage in dvc["stages"].items():
        words = stage["cmd"].split()
        assert words[:2] == ["contactguard", "stage"], f"{name}: {stage['cmd']}"
        out[name] = f"contactguard.stages.{words[2]}"
    return out


def test_every_stage_depends_on_the_code_it_imports() -> None:
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    missing = {}
    for name, module in stage_modules(dvc).items():
        deps = [Path(d) for d in dvc["stages"][name].get("deps", []) if d.startswith("src/")]
        lacking = sorted(str(f) for f in required_files(module) if not any(f == d or d in f.parents for d in deps))
        if lacking:
            missing[name] = lacking
    assert not missing, f"dvc.yaml deps miss modules their stage imports: {missing}"


def test_the_check_sees_a_module_left_out() -> None:
    # the rule bites: the train stage runs the model artifact writer
    assert Path("src/contactguard/artifact.py") in required_files("contactguard.stages.train")


def test_tune_table_depends_on_every_tune_report() -> None:
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    deps = set(dvc["stages"]["tune_table"]["deps"])
    assert {f"reports/tune/{lib}.json" for lib in params["model"]["libraries"]} <= deps
