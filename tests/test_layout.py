"""The package's layering: areas a reader sees from the tree, each importing only the areas before
it (within an area, modules import only those before them in its order), no cycles, none hidden
in a function; the schema imports no implementation; no module much over 400 lines; and
`import bipedjax` stays light."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "bipedjax"
AREAS = {
    "config": ("checks", "env", "reward", "agent", "train", "run", "io", "presets"),
    "envs": ("robot", "rewards", "randomize", "task", "env", "gym"),
    "agents": ("networks", "noise", "replay", "normalizer", "optimizers", "losses", "learner", "biped"),
    "runs": ("log", "restore_errors", "checkpoint"),
    "evaluation": ("rollout", "stats", "gait", "score", "plots", "video", "summary", "report"),
    "training": ("devices", "program", "pipeline", "resume", "trainer"),
    "experiments": ("seedstats", "spec", "store", "runner", "figures", "report", "builtin"),
}
"""The areas in the README's Layout order, each with its modules in order."""
ORDER = [(area, module) for area, modules in AREAS.items() for module in modules]
MAX_LINES = 420


def _imports(path: Path):
    """Every (area, module) of bipedjax a file imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bipedjax"):
            parts = node.module.split(".")
            if len(parts) == 3:
                names.append(tuple(parts[1:]))
            elif len(parts) == 2:  # `from bipedjax.area import module` or a name of the area's __init__
                names += [(parts[1], a.name) for a in node.names if (PACKAGE / parts[1] / f"{a.name}.py").exists()]
                names += [(parts[1], "__init__")] if not names else []
        elif isinstance(node, ast.Import):
            names += [tuple(a.name.split(".")[1:3]) for a in node.names if a.name.count(".") >= 2
                      and a.name.startswith("bipedjax.")]
        found.update(n for n in names if len(n) == 2)
    return found


def test_every_module_is_in_an_area_and_imports_only_what_comes_before_it():
    on_disk = {(p.parent.name, p.stem) for p in PACKAGE.glob("*/*.py") if p.stem != "__init__"}
    assert on_disk == set(ORDER)
    assert {p.name for p in PACKAGE.glob("*.py")} == {"__init__.py"}  # nothing flat beside the areas
    areas = list(AREAS)
    for area, module in ORDER:
        for imported_area, imported in _imports(PACKAGE / area / f"{module}.py"):
            where = f"bipedjax.{area}.{module} imports bipedjax.{imported_area}.{imported}"
            if imported == "__init__":  # an area's re-exports: the area must come before (or be this one's)
                assert areas.index(imported_area) < areas.index(area) or (imported_area == area == "config"), where
                continue
            assert ORDER.index((imported_area, imported)) < ORDER.index((area, module)), where


def test_the_schema_imports_no_implementation():
    for module in AREAS["config"]:
        tree = ast.parse((PACKAGE / "config" / f"{module}.py").read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for name in names:
                top = name.split(".")[0]
                assert top not in ("jax", "jaxlib", "flax", "optax", "orbax", "mujoco", "numpy", "brax"), \
                    f"bipedjax.config.{module} imports {name}"
                assert not name.startswith("bipedjax.") or name.startswith("bipedjax.config"), \
                    f"bipedjax.config.{module} imports {name}"


def test_no_module_is_much_over_400_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long


@pytest.mark.e2e
def test_import_bipedjax_does_not_pull_in_orbax_or_gymnasium():
    code = ("import sys, bipedjax; heavy = sorted({m.split('.')[0] for m in sys.modules} & "
            "{'orbax', 'gymnasium', 'tensorboardX'}); print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"JAX_PLATFORMS": "cpu", "PATH": ""}).stdout.strip().splitlines()[-1]
    assert out == "[]"
