"""The package's layering: every import of a bipedjax module points down the list (no cycles,
none hidden in a function), and `import bipedjax` stays light."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "bipedjax"
LAYERS = ("robot", "rewards", "config", "randomize", "task", "env", "gym", "networks", "noise", "replay", "learner",
          "ddpg", "td3", "program", "rollout", "analysis", "gait", "evaluation", "runlog", "checkpoint", "trainer",
          "plots", "video")
"""The modules in the README's Layout order: each may import only the ones before it."""


def _imports(path: Path):
    """Every bipedjax module a file imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bipedjax"):
            parts = node.module.split(".")
            found.update([parts[1]] if len(parts) > 1 else [a.name for a in node.names])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("bipedjax."))
    return found


def test_every_module_has_a_layer_and_imports_only_layers_above_it():
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert modules == set(LAYERS)
    for name in LAYERS:
        for imported in _imports(PACKAGE / f"{name}.py"):
            assert LAYERS.index(imported) < LAYERS.index(name), f"bipedjax.{name} imports bipedjax.{imported}"


def test_import_bipedjax_does_not_pull_in_orbax_or_gymnasium():
    code = ("import sys, bipedjax; heavy = sorted({m.split('.')[0] for m in sys.modules} & "
            "{'orbax', 'gymnasium', 'tensorboardX'}); print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"JAX_PLATFORMS": "cpu", "PATH": ""}).stdout.strip().splitlines()[-1]
    assert out == "[]"
