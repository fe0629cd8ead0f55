"""Reports of a sweep, laid out like the paper's tables: ``summary.md``, ``summary.csv``, plots, an HTML index.

* Table 1 of the paper: success rate per task (columns grouped by category:
  pushing I-III, grasping IV-V, lifting VI-VII, observe VIII) per method.
* Its in-depth tables: SR, TL, TLS, PE and OSR per method for tasks IV, VI,
  VII and VIII.
* ``summary.csv``: one row per task x method x VLM with n, all five metrics
  and who answered.
* ``success_per_task.png``: grouped bars of SR per task per method.
* ``index.html`` (``zsip report DIR``): the same tables as HTML tables (a
  Jinja2 template, ``templates/index.html``), the plot, and every episode
  with a link to its ``report.html``.

Every row says who answered (:func:`answered_by`): the ``oracle`` (privileged,
an upper bound of a method's menu), a ``model``, a ``person`` (``--vlm human``)
or a ``reader (files)`` (``--vlm files:DIR``: whoever answered the request
folders). The rows a person or a reader answered are the **human baseline**;
they sit beside the model rows, marked in the "Answered by" column.

The tables are computed once (:func:`summary_data`) and written both as
Markdown and as HTML.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path
from typing import Any

from zsip.eval.metrics import summarise

ROMAN = {f"task{i}": r for i, r in enumerate(["I", "II", "III", "IV", "V", "VI", "VII", "VIII"], start=1)}
DEPTH_TASKS = ("task4", "task6", "task7", "task8")
#: the provider name of a VLM string -> who answered
ANSWERED_BY = {"oracle": "oracle", "human": "person", "files": "reader (files)", "none": "–", "replay": "replay"}
HUMAN_BASELINE = ("person", "reader (files)")


def answered_by(vlm: str) -> str:
    """Who gave the replies of a row's VLM string: oracle, model, person, reader (files), replay, or – (none)."""
    return ANSWERED_BY.get(str(vlm).partition(":")[0].strip().lower(), "model")


def _group(rows: list[dict]) -> dict[tuple[str, str, str], list[dict]]:
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["task"], r["method"], r["vlm"])].append(r)
    return groups


def _order(rows, key):
    seen = []
    for r in rows:
        if r[key] not in seen:
            seen.append(r[key])
    return seen


def _fmt(v, digits=2) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def summary_data(rows: list[dict]) -> dict[str, Any]:
    """The tables of a sweep as plain data (what both ``summary.md`` and ``index.html`` show)."""
    from zsip.tasks import registry

    groups = _group(rows)
    reg = registry()
    tasks = [t for t in reg if any(r["task"] == t for r in rows)]
    methods = _order(rows, "method")
    vlms = _order(rows, "vlm")
    task_info = [{"id": t, "roman": ROMAN.get(t, t), "category": reg[t].category, "query": reg[t].query}
                 for t in tasks]
    sr_rows = []
    for m in methods:
        for v in vlms:
            stats = [summarise(groups.get((t, m, v), [])) for t in tasks]
            if all(not s["n"] for s in stats):
                continue
            valid = [s["sr"] for s in stats if s["sr"] is not None]
            sr_rows.append({"method": m, "vlm": v, "answered_by": answered_by(v),
                            "cells": [{"sr": s["sr"], "n": s["n"]} for s in stats],
                            "mean": sum(valid) / len(valid) if valid else None})
    depth = [t for t in DEPTH_TASKS if t in tasks]
    depth_rows = []
    for m in methods:
        for v in vlms:
            cells = []
            for t in depth:
                s = summarise(groups.get((t, m, v), []))
                cells.append(s if s["n"] else None)
            if any(cells):
                depth_rows.append({"method": m, "vlm": v, "answered_by": answered_by(v), "cells": cells})
    crashed = [r for r in rows if r.get("error")]
    return {"n": len(rows), "vlms": vlms, "tasks": task_info, "sr_rows": sr_rows,
            "depth_tasks": [ti for ti in task_info if ti["id"] in depth], "depth_rows": depth_rows,
            "crashed": crashed, "human": any(r["answered_by"] in HUMAN_BASELINE for r in sr_rows)}


HUMAN_NOTE = ("Rows answered by a person (`--vlm human`) or by a reader of request folders (`--vlm files:DIR`) "
              "are the human baseline; `oracle` rows are the privileged oracle, an upper bound of each method's menu.")
DEPTH_NOTE = ("TL and TLS: end-effector travel in metres over all / successful trials; PE: metres from where the "
              "last action ended to the annotated goal; OSR: share of trials stopping within 0.1 m of it.")


def summary_tables(rows: list[dict]) -> str:
    """The Markdown of ``summary.md``."""
    d = summary_data(rows)
    tasks = d["tasks"]
    out = ["# Benchmark summary", "", f"{d['n']} episodes; VLMs: {', '.join(d['vlms'])}.", ""]
    out += ["## Success rate per task (the paper's Table I)", "",
            "| Method | VLM | Answered by | " + " | ".join(f"Task {t['roman']} ({t['category']})" for t in tasks)
            + " | mean |",
            "|---|---|---|" + "---|" * (len(tasks) + 1)]
    for r in d["sr_rows"]:
        out.append(f"| {r['method']} | {r['vlm']} | {r['answered_by']} | "
                   + " | ".join(_fmt(c["sr"], 1) for c in r["cells"]) + f" | {_fmt(r['mean'])} |")
    if d["human"]:
        out += ["", HUMAN_NOTE]
    if d["depth_tasks"]:
        out += ["", "## SR, TL, TLS, PE and OSR (the paper's in-depth tables)", "", DEPTH_NOTE, "",
                "| Method | VLM | Answered by | "
                + " | ".join(f"Task {t['roman']} SR / TL / TLS / PE / OSR" for t in d["depth_tasks"]) + " |",
                "|---|---|---|" + "---|" * len(d["depth_tasks"])]
        for r in d["depth_rows"]:
            cells = ["–" if s is None else
                     f"{_fmt(s['sr'], 1)} / {_fmt(s['tl'])} / {_fmt(s['tls'])} / {_fmt(s['pe'])} / {_fmt(s['osr'], 1)}"
                     for s in r["cells"]]
            out.append(f"| {r['method']} | {r['vlm']} | {r['answered_by']} | " + " | ".join(cells) + " |")
    if d["sr_rows"]:  # the field's third measure beside accuracy and interactions (issue 13)
        out += ["", "## Disturbance of non-target objects", "",
                ("Mean over trials of how far the objects the task's annotation leaves alone moved in all (m), "
                 "and the largest single move."), "",
                "| Method | VLM | " + " | ".join(f"Task {t['roman']} mean / max" for t in tasks) + " |",
                "|---|---|" + "---|" * len(tasks)]
        groups = _group(rows)
        for r in d["sr_rows"]:
            stats = [summarise(groups.get((t["id"], r["method"], r["vlm"]), [])) for t in tasks]
            out.append(f"| {r['method']} | {r['vlm']} | "
                       + " | ".join("–" if not s["n"] else f"{_fmt(s.get('dist'), 3)} / {_fmt(s.get('dist_max'), 3)}"
                                    for s in stats) + " |")
    if d["crashed"]:
        out += ["", f"## Episodes that crashed ({len(d['crashed'])})", ""]
        out += [f"- {r['task']} / {r['method']} / {r['vlm']} / seed {r['seed']}: {r['error']}" for r in d["crashed"]]
    return "\n".join(out) + "\n"


def write_summary(rows: list[dict], out: Path) -> list[Path]:
    """summary.md, summary.csv, success_per_task.png and index.html in ``out``."""
    out = Path(out)
    md = out / "summary.md"
    md.write_text(summary_tables(rows))
    csv_path = out / "summary.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "method", "vlm", "n", "sr", "tl_m", "tls_m", "pe_m", "osr", "disturbance_sum_m",
                    "disturbance_max_m", "answered_by"])
        for (t, m, v), rs in sorted(_group(rows).items()):
            s = summarise(rs)
            w.writerow([t, m, v, s["n"], *(None if s.get(k) is None else round(s[k], 4)
                                           for k in ("sr", "tl", "tls", "pe", "osr", "dist", "dist_max")),
                        answered_by(v)])
    written = [md, csv_path]
    png = plot_success(rows, out / "success_per_task.png")
    if png:
        written.append(png)
    written.append(write_index(rows, out))
    return written


def plot_success(rows: list[dict], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from zsip.tasks import registry

    groups = _group(rows)
    tasks = [t for t in registry() if any(r["task"] == t for r in rows)]
    series = [(m, v) for m in _order(rows, "method") for v in _order(rows, "vlm")
              if any((t, m, v) in groups for t in tasks)]
    if not tasks or not series:
        return None
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(tasks) + 0.3 * len(series)), 3.6))
    width = 0.8 / len(series)
    one_vlm = len(_order(rows, "vlm")) == 1
    for k, (m, v) in enumerate(series):
        srs = [summarise(groups.get((t, m, v), []))["sr"] or 0.0 for t in tasks]
        who = answered_by(v)
        label = m if one_vlm else f"{m} ({v})"
        if who in HUMAN_BASELINE and one_vlm:
            label = f"{m} ({who})"
        ax.bar([i + k * width for i in range(len(tasks))], srs, width, color=plt.cm.tab20(k % 20), label=label,
               hatch="//" if who in HUMAN_BASELINE else None)
    ax.set_xticks([i + 0.4 - width / 2 for i in range(len(tasks))], [f"Task {ROMAN.get(t, t)}" for t in tasks])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.legend(fontsize=7, ncol=min(4, len(series)), loc="upper center", bbox_to_anchor=(0.5, -0.12))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _sr_class(sr: float | None) -> str:
    if sr is None:
        return "na"
    return "hi" if sr >= 0.75 else ("mid" if sr >= 0.35 else "lo")


def write_index(rows: list[dict], out: Path) -> Path:
    """``index.html``: the tables as HTML tables, the plot, and every episode linked to its report."""
    from zsip.eval.report import render_template

    out = Path(out)
    data = summary_data(rows)
    episodes = []
    for r in sorted(rows, key=lambda r: (r["task"], r["method"], r["vlm"], r["seed"])):
        ep = r.get("episode")
        report = f"{ep}/report.html" if ep and (out / ep / "report.html").is_file() else None
        episodes.append({"task": r["task"], "roman": ROMAN.get(r["task"], r["task"]), "method": r["method"],
                         "vlm": r["vlm"], "answered_by": answered_by(r["vlm"]), "seed": r["seed"],
                         "success": bool(r.get("success")), "status": r.get("status", ""),
                         "answer": r.get("answer"), "expected": r.get("expected"), "error": r.get("error"),
                         "report": report, "n_steps": (r.get("metrics") or {}).get("n_steps")})
    files = [name for name in ("summary.md", "summary.csv", "results.jsonl", "config.json") if (out / name).is_file()]
    page = render_template(
        "index.html", data=data, episodes=episodes, fmt=_fmt, sr_class=_sr_class,
        human_note=HUMAN_NOTE.replace("`", ""), depth_note=DEPTH_NOTE,
        plot="success_per_task.png" if (out / "success_per_task.png").is_file() else None,
        files=files, human_baseline=HUMAN_BASELINE,
    )
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
