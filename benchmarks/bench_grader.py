"""The rule grader on the labelled answer set: the confusion matrix, per category, and every disagreement.

Targets (issue 14): no answer labelled wrong or ambiguous is accepted (graded
correct); at least 95 % of the correct paraphrases are accepted. Usage:

    python benchmarks/bench_grader.py [--verbose]

Prints the matrix (rows: the label, columns: the grader's verdict) and exits 0
whatever it shows (the test ``tests/tasks/test_grading.py`` asserts the targets).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.tasks.answer_set

from tests.tasks.answer_set import ANSWERS

from zsip.tasks import get_task
from zsip.tasks.grading import VERDICTS


def grade_all(entries=ANSWERS):
    """(entry, verdict) for every labelled answer."""
    return [(e, get_task(e.task).grade(SimpleNamespace(info=e.info), e.answer)) for e in entries]


def confusion(graded) -> Counter:
    return Counter((e.label, v.verdict) for e, v in graded)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--verbose", action="store_true", help="print every answer with its verdict and reason")
    args = ap.parse_args()
    t0 = time.perf_counter()
    graded = grade_all()
    dt = time.perf_counter() - t0
    m = confusion(graded)
    print(f"{len(graded)} labelled answers over {len({e.task for e, _ in graded})} tasks "
          f"({dt * 1e3 / len(graded):.2f} ms an answer)\n")
    print(f"{'label / graded':16}" + "".join(f"{v:>11}" for v in VERDICTS) + f"{'total':>8}")
    for label in VERDICTS:
        row = [m[(label, v)] for v in VERDICTS]
        print(f"{label:16}" + "".join(f"{n:>11}" for n in row) + f"{sum(row):>8}")
    paraphrases = [(e, v) for e, v in graded if e.label == "correct"]
    accepted = sum(v.correct for _, v in paraphrases)
    false_accepts = [(e, v) for e, v in graded if e.label != "correct" and v.correct]
    print(f"\ncorrect paraphrases accepted: {accepted}/{len(paraphrases)} ({accepted / len(paraphrases):.1%}); "
          f"wrong or ambiguous answers accepted: {len(false_accepts)}")
    print("\nper category (graded as labelled / all):")
    cats = Counter(e.category for e, _ in graded)
    for cat in sorted(cats):
        ok = sum(1 for e, v in graded if e.category == cat and v.verdict == e.label)
        print(f"  {cat:12} {ok:>3}/{cats[cat]}")
    off = [(e, v) for e, v in graded if v.verdict != e.label]
    if off:
        print("\ngraded otherwise than labelled:")
        for e, v in off:
            print(f"  {e.task} {e.answer!r}: labelled {e.label}, graded {v.verdict} ({v.reason})")
    if args.verbose:
        print("\nevery answer:")
        for e, v in graded:
            print(f"  {e.task} {e.answer!r}: {v.verdict} ({v.reason})")


if __name__ == "__main__":
    main()
