"""The dependency direction of STYLE.md: a module imports only from layers to its left.

Also: matplotlib only in plotting modules, no pickle anywhere in the package, and no import cycle
(between layers, inside a layer, inside a package).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "pasmap"

LAYERS = [
    {"errors", "logodds", "geometry", "threads", "row_file", "allocator", "scratch"},
    {"packed", "grid", "raycast", "trajectory"},
    {"lidar", "raster", "actionlets", "approach", "sensor_models", "landmarks", "tracking"},
    {"fusion", "metrics", "evaluation", "pipeline", "model_io", "splits"},
    {"imputation"},
    {"refits"},
    {"selection", "variants", "posteriors"},
    {"online"},
    {"planning"},
    {"export"},
    {"sim", "datasets"},
    {"experiments"},
    {"cli_options"},
    {"cli_commands"},
    {"cli"},
    {"__main__"},
]


def _layer(top: str) -> int:
    for index, names in enumerate(LAYERS):
        if top in names:
            return index
    raise AssertionError(f"module pasmap.{top} is not placed in a layer of tests/test_architecture.py")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def _modules():
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        if rel.parts == ("__init__.py",):
            continue
        yield rel.parts[0].removesuffix(".py"), path


def test_dependency_direction():
    problems = []
    for top, path in _modules():
        for module in _imports(path):
            if not module.startswith("pasmap."):
                continue
            target = module.split(".")[1]
            if target == top:
                continue
            if _layer(target) >= _layer(top):
                problems.append(f"{path.relative_to(PACKAGE)} imports {module}")
    assert not problems, "imports against the layer order:\n" + "\n".join(problems)


def test_sim_and_datasets_are_independent():
    for top, path in _modules():
        imports = _imports(path)
        if top == "sim":
            assert not any(m.startswith("pasmap.datasets") for m in imports), path
            # The closed loop takes the ego's policy as its own protocol: no mapper, no planner.
            assert not any(m.startswith(("pasmap.online", "pasmap.planning")) for m in imports), path
        if top == "datasets":
            assert not any(m.startswith("pasmap.sim") for m in imports), path


#: Modules allowed to pickle, with the reason: nothing a user gives or keeps is ever a pickle.
PICKLE_ALLOWED = {
    # Hands one engine call's shared data to pasmap's own worker processes, as multiprocessing
    # does for every task: a file in a temporary folder that is removed when the call ends.
    "experiments/transport.py",
}


def test_matplotlib_only_in_plot_modules_and_no_pickle():
    for _, path in _modules():
        imports = _imports(path)
        if any(m.split(".")[0] == "matplotlib" for m in imports):
            assert "plot" in path.stem or "figures" in path.stem, f"{path} imports matplotlib"
        if path.relative_to(PACKAGE).as_posix() not in PICKLE_ALLOWED:
            assert not any(m.split(".")[0] in {"pickle", "dill", "joblib"} for m in imports), f"{path} uses pickle"
        assert "allow_pickle=True" not in path.read_text(), path


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.parts[-1] == "__init__" else rel.parts
    return ".".join(parts)


def _import_targets(path: Path, known: set[str]) -> set[str]:
    """pasmap modules that ``path`` imports (anywhere in the file: top level, functions,
    TYPE_CHECKING blocks); ``from package import name`` counts as the submodule when one exists."""
    tree = ast.parse(path.read_text())
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    targets = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            # a submodule when one has that name, else an attribute of the module ``base``
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != here:
                targets.add(name)
    return targets


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_cycle_finder_on_a_hand_made_graph():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_anywhere():
    """No circle between modules: across layers, within a layer and within one package.

    Importing a submodule also runs its package's ``__init__``; that implicit edge is not counted
    (a package may re-export its submodules), but an explicit import of the package is.
    """
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    known = set(paths)
    graph = {name: _import_targets(path, known) for name, path in paths.items()}
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


# --- the house of experiments: thin studies that never import each other ---------------------------

EXPERIMENTS = PACKAGE / "experiments"

#: Modules allowed past the 500-line budget, with the reason (keep this short: split a module rather
#: than list it).
LONG_MODULES: dict[str, str] = {}

#: Top-level experiment modules that dispatch a command to a study (like ``cli``): they may import a
#: study, lazily, inside the function that runs the command.
COMMAND_MODULES = {"plotting", "replay"}


def study_packages(experiments: Path) -> set[str]:
    """The study packages: every package directly under ``experiments``."""
    return {p.parent.name for p in experiments.glob("*/__init__.py")}


def study_import_problems(experiments: Path) -> list[str]:
    """Imports that break the rooms of ``experiments``: a study importing another study, or a shared
    module importing a study (command modules may, but only inside a function)."""
    studies = study_packages(experiments)
    top = experiments.parent.name
    prefix = f"{top}.{experiments.name}."
    problems = []
    for path in sorted(experiments.rglob("*.py")):
        rel = path.relative_to(experiments)
        here = rel.parts[0].removesuffix(".py")
        tree = ast.parse(path.read_text())
        top_level = {id(node) for node in tree.body}
        package = [top, experiments.name, *rel.parts[:-1]]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: resolve against this file's package
                    anchor = package[: len(package) - (node.level - 1)]
                    base = ".".join([*anchor, base] if base else anchor)
                names = [base] + [f"{base}.{alias.name}" for alias in node.names]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            targets = {n[len(prefix) :].split(".")[0] for n in names if n.startswith(prefix)}
            for target in sorted(targets & studies - {here}):
                if here in COMMAND_MODULES and here not in studies and id(node) not in top_level:
                    continue  # a command dispatching to a study when it runs
                kind = "study" if here in studies else "shared module"
                problems.append(f"{rel} ({kind}) imports the study {target}")
    return problems


def test_studies_never_import_each_other():
    problems = study_import_problems(EXPERIMENTS)
    assert not problems, "imports across the studies' rooms:\n" + "\n".join(problems)


def test_the_study_check_fails_on_a_study_importing_another(tmp_path):
    """A throw-away tree: study ``alpha`` imports study ``beta``, shared ``io`` imports ``beta``."""
    experiments = tmp_path / "pasmap" / "experiments"
    for study in ("alpha", "beta"):
        (experiments / study).mkdir(parents=True)
        (experiments / study / "__init__.py").write_text('"""A study."""\n')
    (experiments / "__init__.py").write_text("")
    (experiments / "alpha" / "runner.py").write_text("from pasmap.experiments.beta import config\n")
    (experiments / "beta" / "runner.py").write_text("from pasmap.experiments import io\nfrom . import config\n")
    (experiments / "beta" / "config.py").write_text("from ..alpha import runner\n")
    (experiments / "io.py").write_text("def f():\n    import pasmap.experiments.beta.runner\n")
    (experiments / "plotting.py").write_text("def run():\n    from pasmap.experiments.alpha import runner\n")
    problems = study_import_problems(experiments)
    assert problems == [
        "alpha/runner.py (study) imports the study beta",
        "beta/config.py (study) imports the study alpha",
        "io.py (shared module) imports the study beta",
    ]
    (experiments / "plotting.py").write_text("from pasmap.experiments.alpha import runner\n")
    assert "plotting.py (shared module) imports the study alpha" in study_import_problems(experiments)


def long_modules(package: Path, limit: int = 500) -> dict[str, int]:
    """Modules of ``package`` longer than ``limit`` lines, by path relative to ``package``."""
    found = {}
    for path in sorted(package.rglob("*.py")):
        n = len(path.read_text().splitlines())
        if n > limit:
            found[str(path.relative_to(package))] = n
    return found


def test_no_module_over_500_lines_unless_listed_with_a_reason():
    unlisted = {path: n for path, n in long_modules(PACKAGE).items() if path not in LONG_MODULES}
    assert not unlisted, f"modules over 500 lines (split them, or list them with a reason): {unlisted}"
    assert all(reason.strip() for reason in LONG_MODULES.values())


def test_the_length_check_sees_a_long_module(tmp_path):
    (tmp_path / "short.py").write_text("x = 1\n" * 500)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "long.py").write_text("x = 1\n" * 501)
    assert long_modules(tmp_path) == {"sub/long.py": 501}
