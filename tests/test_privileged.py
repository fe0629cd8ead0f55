"""Methods see only what a real RGB-D camera and a text-prompted segmenter give them (issue 18).

``Frame.seg`` / ``Frame.labels`` / ``Frame.mask()`` are the simulator's
ground-truth segmentation. Only ``Segmenter`` implementations and the
privileged side (oracle, tasks, expert, sim) may read them (``zsip.types.Frame``).
Every module of ``zsip.agent``, ``zsip.baselines`` (but the expert) and
``zsip.perception`` (but the segmenters) is parsed with :mod:`ast` and every
attribute read ``.seg`` / ``.labels`` and every call ``.mask(...)`` is listed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import zsip

SRC = Path(zsip.__file__).parent

#: the packages a method is made of
SCANNED = ("agent", "baselines", "perception")
#: modules there that may read the simulator's segmentation, and why
ALLOWED = {
    "baselines/expert.py": "the expert executes the task's privileged annotation (no VLM, the upper bound)",
    "perception/segment.py": "SimSegmenter: the simulator's Segmenter, masks from the rendered segmentation",
    "perception/grounded_sam.py": "a Segmenter implementation",
}
PRIVILEGED_ATTRIBUTES = {"seg", "labels"}
PRIVILEGED_CALLS = {"mask"}


def privileged_reads(source: str, name: str = "<string>") -> list[str]:
    """``"name:line: expression"`` for every read of ``.seg`` / ``.labels`` and every call ``.mask(...)``."""
    tree = ast.parse(source, name)
    calls = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        read = node.attr in PRIVILEGED_ATTRIBUTES and isinstance(node.ctx, ast.Load)
        call = node.attr in PRIVILEGED_CALLS and id(node) in calls
        if read or call:
            out.append(f"{name}:{node.lineno}: {ast.unparse(node)}{'(...)' if call else ''}")
    return sorted(out, key=lambda s: (s.split(":")[0], int(s.split(":")[1])))


def scanned_files() -> list[Path]:
    files = [p for pkg in SCANNED for p in sorted((SRC / pkg).rglob("*.py"))]
    return [p for p in files if p.relative_to(SRC).as_posix() not in ALLOWED]


def test_the_scan_covers_the_methods():
    names = {p.relative_to(SRC).as_posix() for p in scanned_files()}
    assert {"agent/policy.py", "baselines/moka.py", "baselines/pivot.py", "perception/enhanced.py",
            "perception/obstacles.py"} <= names
    assert not names & set(ALLOWED)
    for allowed in ALLOWED:
        assert (SRC / allowed).is_file(), f"{allowed} is allowed but does not exist: update ALLOWED"


def test_the_scanner_finds_reads_and_calls():
    code = ("def f(frame, step):\n"
            "    a = frame.seg >= 4\n"
            "    b = step.frame.labels.index('x')\n"
            "    c = frame.mask('eraser')\n"
            "    frame.seg = None\n"  # a write is no read
            "    d = seg.mask\n"  # a Segment's mask attribute is no call
            "    return a, b, c, d\n")
    found = privileged_reads(code, "x.py")
    assert found == ["x.py:2: frame.seg", "x.py:3: step.frame.labels", "x.py:4: frame.mask(...)"]


def test_no_method_reads_the_simulators_segmentation():
    found = [hit for p in scanned_files()
             for hit in privileged_reads(p.read_text(encoding="utf-8"), p.relative_to(SRC).as_posix())]
    assert not found, ("methods must not read the simulator's segmentation (Frame.seg / Frame.labels / "
                       "Frame.mask): use a Segmenter's masks or zsip.perception.obstacles instead. Found:\n  "
                       + "\n  ".join(found))
