"""The dependency direction of STYLE.md: a module imports only from layers to its left.

Also: matplotlib only in plotting modules, and no pickle anywhere in the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "pasmap"

LAYERS = [
    {"errors", "logodds", "geometry"},
    {"grid", "raycast", "trajectory"},
    {"lidar", "raster", "actionlets", "sensor_models", "landmarks", "tracking"},
    {"fusion", "metrics", "evaluation", "pipeline"},
    {"imputation"},
    {"sim", "datasets"},
    {"experiments"},
    {"cli"},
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
        if top == "datasets":
            assert not any(m.startswith("pasmap.sim") for m in imports), path


def test_matplotlib_only_in_plot_modules_and_no_pickle():
    for _, path in _modules():
        imports = _imports(path)
        if any(m.split(".")[0] == "matplotlib" for m in imports):
            assert "plot" in path.stem or "figures" in path.stem, f"{path} imports matplotlib"
        assert not any(m.split(".")[0] in {"pickle", "dill", "joblib"} for m in imports), f"{path} uses pickle"
        assert "allow_pickle=True" not in path.read_text(), path
