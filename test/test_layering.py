"""The package's layers, read from the source with ``ast`` (no module is imported).

Rules (docs: README, /work/shared/docs/DESIGN.md):
- ``core -> policy -> planning -> eval -> ros``: a module never imports a later layer, at module
  level or inside a function, absolute or relative; ``mats_ros/cli.py`` (the one command) may
  import every layer; the package's top-level modules count as ``core``.
- ``rclpy`` only under ``mats_ros/ros/``.
- ``torch`` only in ``mats_ros/policy/``; at module level only in the training modules
  (``network``, ``ppo``, ``train``) and what imports them at module level, so every other module
  imports without torch (the inference runtimes import it inside the function that needs it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "mats_ros"
LAYERS = ("core", "policy", "planning", "eval", "ros", "viz")
#: Packages that sit beside a layer: the fake warehouse fleet is a model over core only.
SIBLINGS = {"fleets": "core"}
TOP = len(LAYERS)  # cli.py
#: The modules that may import torch at module level (training: the network, PPO, the trainer).
TORCH_AT_MODULE_LEVEL = {"mats_ros.policy.network", "mats_ros.policy.ppo", "mats_ros.policy.train",
                         "mats_ros.policy.heldout", "mats_ros.policy.recipe", "mats_ros.policy.train_progress"}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE_DIR.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int:
    """The layer index of a ``mats_ros`` module (``cli`` above every layer)."""
    parts = module.split(".")
    if len(parts) == 1:
        return 0
    if parts[1] == "cli":
        return TOP
    name = SIBLINGS.get(parts[1], parts[1])
    if name not in LAYERS:
        if parts[1].endswith("__") or module.count(".") == 1 and (PACKAGE_DIR / f"{parts[1]}.py").exists():
            return 0  # top-level helper modules of the package (e.g. __init__, __main__)
        raise AssertionError(f"{module}: package {parts[1]!r} is in no layer; add it to LAYERS or SIBLINGS")
    return LAYERS.index(name)


def imports(source: str, module: str, is_package: bool = False) -> list[tuple[str, int, bool]]:
    """``(imported module, line, at module level)`` for every import statement in ``source``
    (relative imports resolved against ``module``), and every ``__import__`` /
    ``importlib.import_module`` call with a constant string."""
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]
    out: list[tuple[str, int, bool]] = []
    function_nodes = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for inner in ast.walk(node):
                if inner is not node:
                    function_nodes.add(id(inner))
    for node in ast.walk(tree):
        top = id(node) not in function_nodes
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None or node.level:
                # "from . import x" / "from ..policy import evaluator": x may be a module
                out += [(f"{target}.{a.name}", node.lineno, top) for a in node.names]
            out.append((target, node.lineno, top))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            if name in ("__import__", "import_module"):
                out.append((node.args[0].value, node.lineno, top))
    return out


def violations(path_name: str, module: str, source: str, is_package: bool = False) -> list[str]:
    """Every import in one module's source that breaks a rule of the module docstring."""
    bad: dict[tuple[int, str], str] = {}  # (line, rule) -> message: one per statement and rule
    mine = layer_of(module)
    in_ros = module.startswith("mats_ros.ros")
    in_policy = module.startswith("mats_ros.policy")
    for target, line, top in imports(source, module, is_package):
        root = target.split(".")[0]
        rules = []
        if root == "mats_ros" and layer_of(target) > mine:
            rules.append(f"layer {_layer_name(layer_of(target))} after {_layer_name(mine)}")
        if root == "rclpy" and not in_ros:
            rules.append("rclpy outside mats_ros/ros")
        if root == "torch" and not in_policy:
            rules.append("torch outside mats_ros/policy")
        elif root == "torch" and top and module not in TORCH_AT_MODULE_LEVEL:
            rules.append("torch at module level outside the training modules")
        for rule in rules:
            bad.setdefault((line, rule), f"{path_name}:{line}: {module} imports {target} ({rule})")
    return list(bad.values())


def _layer_name(layer: int) -> str:
    return LAYERS[layer] if layer < TOP else "cli"


def package_modules() -> list[tuple[Path, str]]:
    return [(p, module_name(p)) for p in sorted(PACKAGE_DIR.rglob("*.py"))]


def test_every_module_is_parsed():
    found = {m for _, m in package_modules()}
    # the layers and the one command exist where the rules expect them
    assert {"mats_ros.cli", "mats_ros.core.world", "mats_ros.policy.network", "mats_ros.planning.mcts",
            "mats_ros.eval.runner", "mats_ros.ros.planner_node"} <= found


def test_no_import_runs_against_the_layers():
    bad = []
    for path, module in package_modules():
        bad += violations(str(path.relative_to(PACKAGE_DIR.parent)), module, path.read_text(),
                          path.name == "__init__.py")
    assert not bad, "\n".join(bad)


def test_modules_that_import_the_training_modules_at_module_level_are_training_modules():
    # torch arrives transitively too: a module-level import of network/ppo/train makes a module
    # a training module, which must be listed
    bad = []
    for path, module in package_modules():
        for target, line, top in imports(path.read_text(), module, path.name == "__init__.py"):
            if top and target in TORCH_AT_MODULE_LEVEL and module not in TORCH_AT_MODULE_LEVEL:
                bad.append(f"{path.name}:{line}: {module} imports {target} at module level")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module, source, expected", [
    ("mats_ros.core.world", "from ..eval.runner import planner_rng\n", "layer eval after core"),
    ("mats_ros.planning.mats_lp", "def f():\n    from ..ros import codecs\n", "layer ros after planning"),
    ("mats_ros.policy.features", "import mats_ros.planning.mcts\n", "layer planning after policy"),
    ("mats_ros.eval.runner", "import importlib\nimportlib.import_module('mats_ros.ros.dds')\n",
     "layer ros after eval"),
    ("mats_ros.planning.greedy", "import rclpy\n", "rclpy outside mats_ros/ros"),
    ("mats_ros.planning.greedy", "def f():\n    import torch\n", "torch outside mats_ros/policy"),
    ("mats_ros.policy.features", "import torch\n", "torch at module level"),
])
def test_the_checker_catches_a_wrong_import(module, source, expected):
    found = violations("x.py", module, source)
    assert len(found) == 1 and expected in found[0], found


@pytest.mark.parametrize("module, source", [
    ("mats_ros.eval.runner", "from ..planning.registry import make_planner\nfrom ..core import grid\n"),
    ("mats_ros.cli", "import mats_ros.ros.fleet_cli\n"),
    ("mats_ros.ros.qos", "from rclpy.qos import QoSProfile\n"),
    ("mats_ros.policy.evaluator", "def f():\n    import torch\n"),
    ("mats_ros.policy.train", "import torch\n"),
    ("mats_ros.planning", "from . import greedy\n"),
])
def test_the_checker_accepts_a_right_import(module, source):
    assert violations("x.py", module, source, module == "mats_ros.planning") == []


def test_building_the_cli_imports_neither_torch_nor_rclpy():
    """Every sub-command's parser is built at start (``mats-ros maps`` included): none may pull in
    the training stack or ROS."""
    import subprocess
    import sys

    code = ("import sys, mats_ros.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('torch', 'rclpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
