"""Layers import downward only: spec -> compile -> envs/learn -> eval -> run -> cli (an AST scan of every
import statement, at module level and inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hilma"

# Which hilma subpackages each layer must never import. Shared modules (errors, storage, store, tracking,
# registry, gait, sim) sit below the layers that use them.
FORBIDDEN = {
    "spec": ("compile", "envs", "learn", "eval", "run", "cli", "sim", "gait", "store"),
    "compile": ("envs", "learn", "eval", "run", "cli", "store"),
    "envs": ("eval", "run", "cli"),
    "learn": ("eval", "run", "cli"),
    "eval": ("run", "cli"),
    "run": ("cli",),
}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names if node.module == "hilma"]
    return out


def violations(layer: str) -> list[str]:
    bad = []
    for path in sorted((PKG / layer).rglob("*.py")):
        for line, module in imported_modules(path):
            parts = module.split(".")
            if parts[0] == "hilma" and len(parts) > 1 and parts[1] in FORBIDDEN[layer]:
                bad.append(f"{path.relative_to(PKG.parent)}:{line}: imports {module}")
    return bad


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_only_downward(layer):
    assert violations(layer) == []


def test_eval_never_imports_run():
    assert not [v for v in violations("eval") if "hilma.run" in v]


def test_the_scan_sees_imports_inside_functions(tmp_path, monkeypatch):
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "m.py").write_text("def f():\n    from hilma.run.jobs import navload\n")
    monkeypatch.setattr(__import__(__name__), "PKG", tmp_path)
    assert [v.split("/", 1)[1] for v in violations("eval")] == ["eval/m.py:2: imports hilma.run.jobs"]
