"""``report.html``: an episode as a page, from a Jinja2 template (``templates/report.html``).

The page shows the task, the query, the answer against the expected one, the
verdict, the method, the VLM and who answered (oracle, model, person, reader
of request folders), the metrics, the animation and the final wrist image,
then each step in order: the images the step's questions showed (the wrist
image, the annotated Enhanced Observation, cam2), the analyser's reply (its
fields and the raw text, re-asks included), the policy's reply, the action
with its parameters, whether it executed, and its outcome; the system
prompts are folded under each step. Every image and link points at a file
inside the episode folder that exists (a missing file is named, not linked).
The page needs no network: one HTML file with its own CSS, the images beside it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from zsip.eval.records import json_default
from zsip.types import Episode

TEMPLATES = Path(__file__).with_name("templates")
_ENV = None

#: the analyser's reply fields shown as a list, in this order
ANALYSIS_FIELDS = (("objects", "Objects"), ("thought", "Thought"), ("target_object", "Target object"),
                   ("analysis_of_action", "Analysis of action"), ("action", "Action"), ("output", "Output"),
                   ("answer", "Answer"))


def render_template(name: str, **ctx: Any) -> str:
    """Render one of ``zsip/eval/templates`` (HTML autoescaped)."""
    global _ENV
    if _ENV is None:
        import jinja2

        _ENV = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                                  autoescape=jinja2.select_autoescape(["html"]), trim_blocks=True, lstrip_blocks=True)
    return _ENV.get_template(name).render(**ctx)


def _value(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (int, float)) for x in v):
            return "[" + ", ".join(f"{x:.3f}" if isinstance(x, float) else str(x) for x in v) + "]"
        return ", ".join(_value(x) for x in v)
    if isinstance(v, dict):
        return json.dumps(v, default=json_default, ensure_ascii=False)
    return str(v)


def _image(out: Path, name: str, rel: str | None) -> dict[str, Any]:
    ok = bool(rel) and (out / rel).is_file()
    return {"name": name, "src": rel if ok else None, "missing": rel if rel and not ok else None}


def step_view(out: Path, s: Any) -> dict[str, Any]:
    """What the template shows of one step (a ``StepRecord`` or its JSON dict)."""
    get = (lambda k, d=None: s.get(k, d)) if isinstance(s, dict) else (lambda k, d=None: getattr(s, k, d))
    a = get("analysis") or {}
    action = dict(get("action") or {})
    choice = action.pop("choice", None)
    detail = action.pop("detail", None)
    kind = action.pop("kind", None)
    analysis = [(label, _value(a[k])) for k, label in ANALYSIS_FIELDS if a.get(k) not in (None, "", [])]
    analysis += [(k.replace("_", " ").capitalize(), _value(v)) for k, v in a.items()
                 if k not in dict(ANALYSIS_FIELDS) and v not in (None, "", [])]
    executed = bool(get("executed"))
    if not get("action"):
        state = "answered" if a.get("output") == "stop" or a.get("answer") else "no action"
    else:
        state = "executed" if executed else "failed"
    return {
        "t": get("t"),
        "state": state,
        "images": [_image(out, n, r) for n, r in (get("images") or {}).items()],
        "analysis": analysis,
        "action_kind": kind,
        "action_detail": detail,
        "action_params": [(k, _value(v)) for k, v in action.items() if v is not None],
        "choice": [(k, _value(v)) for k, v in (choice or {}).items() if v not in (None, "")],
        "outcome": get("outcome") or "",
        "replies": [(role, list(r)) for role, r in (get("replies") or {}).items() if r],
        "prompts": list((get("prompts") or {}).items()),
    }


def write_report(ep: Episode, out: Path, animation: str | None = None) -> Path:
    """Write ``out/report.html`` for ``ep`` (images referred to relative to ``out``)."""
    from zsip.eval.summary import answered_by

    out = Path(out)
    metrics = [(k, _value(v)) for k, v in (ep.metrics or {}).items() if not isinstance(v, dict)]
    nested = [(k, v) for k, v in (ep.metrics or {}).items() if isinstance(v, dict)]
    extra = [_image(out, "cam1 over the episode", animation)] if animation else []
    final = "images/final_cam1.png"
    if (out / final).is_file():
        extra.append(_image(out, "cam1 at the end", final))
    page = render_template(
        "report.html", ep=ep, status="success" if ep.success else "failure", answered_by=answered_by(ep.vlm),
        metrics=metrics, nested=[(k, json.dumps(v, indent=1, default=json_default)) for k, v in nested],
        extra=extra, steps=[step_view(out, s) for s in ep.steps],
        files=[n for n in ("episode.json",) if (out / n).is_file()],
    )
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
