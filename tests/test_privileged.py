"""Methods see only what a real RGB-D camera and a text-prompted segmenter give them (issue 18).

``Frame.seg`` / ``Frame.labels`` / ``Frame.mask()`` are the simulator's
ground-truth segmentation. Only ``Segmenter`` implementations and the
privileged side (oracle, tasks, expert, sim) may read them (``zsip.types.Frame``).
Every module of ``zsip.agent``, ``zsip.baselines`` (but the expert) and
``zsip.perception`` (but the segmenters) is parsed with :mod:`ast` and every
read of a frame's ``.seg`` / ``.labels`` and call of its ``.mask(...)`` is
listed (see :func:`privileged_reads` for what counts as a frame's).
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
#: single reads allowed elsewhere, by (module, expression), and why
ALLOWED_READS = {
    ("perception/zoom.py", "native.seg"): "crop_frame carries the segmentation into the cropped Frame unchanged, so "
                                          "that a Segmenter can segment the zoomed view; nothing is decided from it",
}
PRIVILEGED_ATTRIBUTES = {"seg", "labels"}
#: receivers of a ``.mask(...)`` call that are frames (a ZoomedView's ``view.mask(full_mask)`` maps a mask: not one)
FRAME_NAMES = ("frame", "cam1", "cam2", "native")


def _receiver(node: ast.expr) -> str:
    """The last name of an attribute chain: ``frame`` for ``frame``, ``cam1`` for ``step.obs.cam1``."""
    return node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else ""


def privileged_reads(source: str, name: str = "<string>") -> list[str]:
    """``"name:line: expression"`` for every read of a frame's ``seg`` / ``labels`` and call of its ``mask``.

    ``x.seg`` and ``x.labels`` count on anything but ``self`` (a class's own
    field, e.g. the labels an overlay drew); ``x.mask(...)`` counts where ``x``
    is named like a frame or the argument is text (a label).
    """
    tree = ast.parse(source, name)
    out = []
    for node in ast.walk(tree):
        hit = None
        if (isinstance(node, ast.Attribute) and node.attr in PRIVILEGED_ATTRIBUTES and isinstance(node.ctx, ast.Load)
                and _receiver(node.value) != "self"):
            hit = ast.unparse(node)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "mask":
            text = bool(node.args) and isinstance(node.args[0], (ast.Constant, ast.JoinedStr)) and (
                not isinstance(node.args[0], ast.Constant) or isinstance(node.args[0].value, str))
            if text or any(f in _receiver(node.func.value).lower() for f in FRAME_NAMES):
                hit = f"{ast.unparse(node.func)}(...)"
        if hit and (name, hit) not in ALLOWED_READS:
            out.append(f"{name}:{node.lineno}: {hit}")
    return sorted(set(out), key=lambda s: (s.split(":")[0], int(s.split(":")[1]), s))


def scanned_files() -> list[Path]:
    files = [p for pkg in SCANNED for p in sorted((SRC / pkg).rglob("*.py"))]
    return [p for p in files if p.relative_to(SRC).as_posix() not in ALLOWED]


def test_the_scan_covers_the_methods():
    names = {p.relative_to(SRC).as_posix() for p in scanned_files()}
    assert {"agent/policy.py", "baselines/moka.py", "baselines/pivot.py", "perception/enhanced.py",
            "perception/obstacles.py"} <= names
    assert not names & set(ALLOWED)
    for allowed in [*ALLOWED, *(m for m, _ in ALLOWED_READS)]:
        assert (SRC / allowed).is_file(), f"{allowed} is allowed but does not exist: update ALLOWED"


def test_the_scanner_finds_reads_and_calls():
    code = ("def f(frame, step):\n"
            "    a = frame.seg >= 4\n"
            "    b = step.frame.labels.index('x')\n"
            "    c = frame.mask('eraser')\n"
            "    frame.seg = None\n"  # a write is no read
            "    d = seg.mask\n"  # a Segment's mask attribute is no call
            "    e = view.mask(full_mask), self.labels\n"  # a ZoomedView maps a mask; a class's own labels field
            "    g = step.obs.cam1.mask(label), other.mask('book')\n"
            "    return a, b, c, d\n")
    found = privileged_reads(code, "x.py")
    assert found == ["x.py:2: frame.seg", "x.py:3: step.frame.labels", "x.py:4: frame.mask(...)",
                     "x.py:8: other.mask(...)", "x.py:8: step.obs.cam1.mask(...)"]
    assert privileged_reads("def f(native):\n    return native.seg\n", "perception/zoom.py") == []


def test_no_method_reads_the_simulators_segmentation():
    found = [hit for p in scanned_files()
             for hit in privileged_reads(p.read_text(encoding="utf-8"), p.relative_to(SRC).as_posix())]
    assert not found, ("methods must not read the simulator's segmentation (Frame.seg / Frame.labels / "
                       "Frame.mask): use a Segmenter's masks or zsip.perception.obstacles instead. Found:\n  "
                       + "\n  ".join(found))
