"""Layers that only look down: no module of ``zsip`` imports from a layer above its own (DESIGN.md, "Layers").

Every module under ``src/zsip`` is parsed (not imported) with :mod:`ast`;
every ``import`` and ``from ... import`` anywhere in it counts (inside
functions and ``if TYPE_CHECKING:`` blocks too), and so do
``importlib.import_module("zsip...")`` / ``__import__("zsip...")`` calls with
a literal name and ``"zsip.module:attribute"`` strings (the tables a factory
imports from lazily). Each module maps to its layer; a layer may import
itself and what its row allows, and everything those allow in turn.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import zsip

SRC = Path(zsip.__file__).parent

#: modules at the bottom: they import nothing of zsip but each other
BOTTOM = {"zsip", "zsip.types", "zsip.errors", "zsip.extras", "zsip.embedding"}

#: layer -> the layers it may import besides itself (each of those brings what it may import)
MAY_IMPORT: dict[str, set[str]] = {
    "bottom": set(),
    "vlm": {"bottom"},
    "sim": {"bottom"},
    "robot": {"sim"},
    "perception": {"sim"},
    "tasks": {"sim", "robot", "perception"},
    "oracle": {"tasks", "vlm"},  # and, of the agent, its question types only (ORACLE_MAY_IMPORT)
    "agent": {"vlm", "tasks", "perception", "robot", "sim"},
    "lab": {"agent", "vlm", "tasks", "perception", "robot", "sim"},  # a real robot's rig, lab.yaml, calibration
    "baselines": {"agent", "oracle"},
    "eval": {"baselines", "agent", "oracle", "lab", "vlm", "tasks", "perception", "robot", "sim"},
    "cli": {"eval", "baselines", "agent", "oracle", "lab", "vlm", "tasks", "perception", "robot", "sim"},
}
#: what the oracle may use of the agent: the typed questions it answers
ORACLE_MAY_IMPORT = "zsip.agent.questions"

_PACKAGES = {"vlm", "sim", "robot", "perception", "tasks", "oracle", "agent", "lab", "baselines", "eval"}
_IMPORT_CALLS = {"import_module", "__import__"}
_REFERENCE = re.compile(r"(zsip(?:\.\w+)+):\w+(?:\.\w+)*")  # "zsip.vlm.replay:ReplayVLM"


def layer_of(module: str) -> str | None:
    """The layer of a ``zsip`` module name, or None for a module the table does not place."""
    if module in BOTTOM:
        return "bottom"
    parts = module.split(".")
    if parts[0] != "zsip" or len(parts) < 2:
        return None
    if parts[1] in _PACKAGES:
        return parts[1]
    if parts[1] in ("cli", "__main__"):
        return "cli"
    return None


@functools.cache
def allowed(layer: str) -> frozenset[str]:
    """``layer`` and every layer below it that it may import, transitively."""
    out = {layer, "bottom"}
    for lower in MAY_IMPORT[layer]:
        out |= allowed(lower)
    return frozenset(out)


def may_import(importer: str, target: str) -> bool:
    """Whether module ``importer`` may import module ``target`` (both ``zsip`` names)."""
    src, dst = layer_of(importer), layer_of(target)
    if src is None or dst is None:
        return False
    if dst in allowed(src):
        return True
    return src == "oracle" and (target == ORACLE_MAY_IMPORT or target.startswith(ORACLE_MAY_IMPORT + "."))


def modules(root: Path = SRC) -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _absolute(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of a relative import ``from .<level> name`` made in ``module``."""
    base = module.split(".")
    if not is_package:
        base.pop()
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports_of(source: str, module: str, is_package: bool, known: set[str]) -> list[tuple[int, str]]:
    """``(line, zsip module)`` for every import of a zsip module in ``source`` (the code of ``module``)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, is_package, node.level, node.module) if node.level else node.module
            for a in node.names:  # ``from zsip import tasks`` imports the module zsip.tasks
                sub = f"{base}.{a.name}"
                out.append((node.lineno, sub if sub in known else base))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name in _IMPORT_CALLS and isinstance(node.args[0].value, str):
                out.append((node.lineno, node.args[0].value))
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and _REFERENCE.fullmatch(node.value):
            out.append((node.lineno, _REFERENCE.fullmatch(node.value).group(1)))
    return sorted({(line, m) for line, m in out if m == "zsip" or m.startswith("zsip.")})


def violations(root: Path = SRC) -> list[str]:
    """One line per upward import (or module the layer table does not place)."""
    found = modules(root)
    known = set(found)
    out = []
    for module, path in found.items():
        rel = path.relative_to(root.parent)
        if layer_of(module) is None:
            out.append(f"{rel}: {module} is in no layer of the table (add it to tests/test_layers.py)")
            continue
        for line, target in imports_of(path.read_text(), module, path.name == "__init__.py", known):
            if not may_import(module, target):
                out.append(f"{rel}:{line}: {module} ({layer_of(module)}) imports {target} ({layer_of(target)})")
    return out


def test_no_import_runs_up_the_layers():
    bad = violations()
    assert not bad, f"{len(bad)} upward import(s):\n" + "\n".join(bad)


def test_the_checker_sees_lazy_relative_and_string_imports():
    code = '''
import importlib
from . import world
from ..agent import policy

def later():
    from zsip.eval.records import prepare_dir
    importlib.import_module("zsip.baselines.moka")
    __import__("zsip.cli")
    return {"oracle": "zsip.oracle.provider:OracleVLM"}
'''
    known = {"zsip.sim.world", "zsip.agent.policy"}
    got = [m for _, m in imports_of(code, "zsip.sim.objects", False, known)]
    assert sorted(got) == ["zsip.agent.policy", "zsip.baselines.moka", "zsip.cli", "zsip.eval.records",
                           "zsip.oracle.provider", "zsip.sim.world"]
    assert [may_import("zsip.sim.objects", m) for m in got] == [m == "zsip.sim.world" for m in got]


def test_the_layer_table():
    assert may_import("zsip.robot.planner", "zsip.sim.world")
    assert not may_import("zsip.perception.grid", "zsip.robot.kinematics")
    assert may_import("zsip.tasks.base", "zsip.perception.segment")
    assert may_import("zsip.oracle.reasoner", "zsip.agent.questions.base")
    assert not may_import("zsip.oracle.reasoner", "zsip.agent.policy")
    assert not may_import("zsip.agent.loop", "zsip.oracle.reasoner")
    assert may_import("zsip.baselines.moka", "zsip.oracle")
    assert not may_import("zsip.vlm.factory", "zsip.tasks")
    assert not may_import("zsip.eval.bench", "zsip.cli") and may_import("zsip.cli", "zsip.eval.bench")
    assert may_import("zsip.embedding", "zsip.extras") and not may_import("zsip.embedding", "zsip.sim.world")
