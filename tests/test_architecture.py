"""The layout's rules (issue 10): the layers import only what lies below them, every TensorDict key
is defined once (tbde/envs/keys.py), files stay short, and the world never imports torch."""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "tbde"
#: config (tbde/config.py, shared validation) -> world -> envs -> networks -> objectives -> methods -> planner
#: -> physics (the MuJoCo engine) -> training / evaluation (tbde-eval's and tbde-sim's experiments) -> cli
LAYERS = {"config": -1, "world": 0, "envs": 1, "networks": 2, "objectives": 3, "methods": 4, "planner": 5,
          "physics": 6, "training": 7, "evaluation": 7, "cli": 8}


def _modules():
    return sorted(p for p in ROOT.rglob("*.py") if p.parent != ROOT)


def _imports(path: pathlib.Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_layer_above_it(path):
    layer = path.relative_to(ROOT).parts[0]
    for name in _imports(path):
        parts = name.split(".")
        if parts[0] == "tbde" and len(parts) > 1 and parts[1] in LAYERS:
            assert LAYERS[parts[1]] <= LAYERS[layer], f"{path.relative_to(ROOT)} ({layer}) imports {name}"


def test_shared_validation_is_the_bottom_layer():
    """tbde/config.py (ConfigError, need, ...) imports nothing of tbde, so every layer can import it."""
    names = _imports(ROOT / "config.py")
    assert not [n for n in names if n.split(".")[0] == "tbde"], names


def test_need_and_config_error_come_from_tbde_config():
    """One home for the shared validation: no module takes it from where it used to live."""
    shared = {"ConfigError", "need", "one_of", "seed_field", "check_keys"}
    for path in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module != "tbde.config":
                taken = shared & {a.name for a in node.names}
                assert not taken, f"{path.relative_to(ROOT)} takes {taken} from {node.module}"


def test_the_world_never_imports_torch_or_an_rl_library():
    for path in (ROOT / "world").glob("*.py"):
        top = {name.split(".")[0] for name in _imports(path)}
        assert not top & {"torch", "tensordict", "torchrl", "gymnasium", "pettingzoo"}, path.name


def test_every_tensordict_key_is_defined_once():
    """Only tbde/envs/keys.py spells the agent group or builds a key tuple from its name."""
    for path in ROOT.rglob("*.py"):
        if path.name == "keys.py":
            continue
        rel = path.relative_to(ROOT)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
                assert node.value.value != "agents", f"{rel}:{node.lineno} defines 'agents'"
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Tuple):
                first = node.value.elts[0] if node.value.elts else None
                groups = ("agents", "state", "collector")
                assert not (isinstance(first, ast.Constant) and first.value in groups), (
                    f"{rel}:{node.lineno} defines a TensorDict key outside keys.py")


def test_files_stay_short():
    """Past ~450 lines a file usually holds two jobs."""
    for path in ROOT.rglob("*.py"):
        rel = str(path.relative_to(ROOT))
        assert len(path.read_text().splitlines()) <= 450, f"{rel} has more than 450 lines"
