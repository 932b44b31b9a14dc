"""The package's layering: every import of a bipedjax module points down the list (no cycles,
none hidden in a function), and `import bipedjax` stays light."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "bipedjax"
LAYERS = ("robot", "rewards", "checks", "networks", "noise", "replay", "learner", "ddpg", "td3", "td3c51", "learners",
          "devices", "config", "config_io", "presets", "randomize", "task", "env", "gym", "program", "pipeline", "rollout", "eval_stats", "gait",
          "eval_training", "runlog", "checkpoint", "td_errors", "trainer", "plots", "video", "eval_report", "seedstats", "experiment",
          "experiments", "experiment_report")
"""The modules in the README's Layout order: each may import only the ones before it."""
REGISTRY = "learners"
"""The learner registry: the only module that imports a learner's module."""


def _imports(path: Path):
    """Every bipedjax module a file imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bipedjax"):
            parts = node.module.split(".")
            # `from bipedjax import X`: X is a module, or one of the package's own names (GL_IMPORT_ERROR)
            found.update([parts[1]] if len(parts) > 1 else
                         [a.name for a in node.names if (PACKAGE / f"{a.name}.py").exists()])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("bipedjax."))
    return found


def test_every_module_has_a_layer_and_imports_only_layers_above_it():
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert modules == set(LAYERS)
    for name in LAYERS:
        for imported in _imports(PACKAGE / f"{name}.py"):
            assert LAYERS.index(imported) < LAYERS.index(name), f"bipedjax.{name} imports bipedjax.{imported}"


def _learner_modules():
    """The modules that define a registered learner (a class with a `name` and `learn`)."""
    found = set()
    for name in LAYERS:
        tree = ast.parse((PACKAGE / f"{name}.py").read_text())
        for node in tree.body:
            if isinstance(node, ast.ClassDef):
                attrs = {t.id for n in node.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
                methods = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
                if "name" in attrs and ("learn" in methods or "critic_loss" in methods or "_target" in methods):
                    found.add(name)
    return found


def test_only_the_registry_imports_a_learner_module():
    learners = _learner_modules()
    assert {"ddpg", "td3", "td3c51"} <= learners
    for name in LAYERS:
        # a learner may build on another (TD3 on DDPG); nothing outside the learner layer may
        imported = _imports(PACKAGE / f"{name}.py") & learners
        if name in learners or name == REGISTRY:
            continue
        assert not imported, f"bipedjax.{name} imports the learner module(s) {sorted(imported)}: use bipedjax.learners"


def test_a_learner_name_appears_in_its_file_and_the_registry_only():
    for path in sorted(PACKAGE.glob("*.py")):
        text = path.read_text()
        if path.stem not in ("td3c51", REGISTRY):
            assert "td3c51" not in text and "TD3C51" not in text, f"{path.name} names the td3c51 learner"


@pytest.mark.e2e
def test_import_bipedjax_does_not_pull_in_orbax_or_gymnasium():
    code = ("import sys, bipedjax; heavy = sorted({m.split('.')[0] for m in sys.modules} & "
            "{'orbax', 'gymnasium', 'tensorboardX'}); print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"JAX_PLATFORMS": "cpu", "PATH": ""}).stdout.strip().splitlines()[-1]
    assert out == "[]"
