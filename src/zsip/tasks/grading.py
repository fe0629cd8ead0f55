"""The rule grader: is a short answer correct, wrong, or ambiguous?

A task's :class:`~zsip.tasks.base.Answer` lists what is accepted (the answer
and its paraphrases), its **rejected near-misses** (``"usb cable"`` for the
pen drive) and the **vague** phrasings that name no single thing
(``"clips"``). :func:`grade` reads the answer field of a reply (the paper's
``Answer:``), never the whole reply, and decides:

``correct``
    an accepted phrasing is named, not negated, with no hedge, no
    alternative and no other object beside it;
``ambiguous``
    the answer names the goal but hedges ("maybe", "I cannot tell", "X or
    Y"), lists it among other objects, or is too vague (counts as not
    successful; reported apart);
``wrong``
    anything else: no answer, a statement that it cannot answer, the goal
    negated ("not German, French"), a near-miss or another object.

How it reads an answer:

* **normalised**: accents and case gone, contractions expanded ("can't" ->
  "can not"), ``/`` read as "or"; cut into clauses at punctuation and at
  "but", "rather", "instead", so that a negation covers only its clause
  ("not German, French" negates German, not French);
* **mentions**: the longest known phrase wins where phrases overlap, so
  "usb cable" (rejected) is not read as "usb"; object words are compared
  with a light plural stemming ("screws" names a screw);
* **other objects**: every phrase that any registered task accepts or
  rejects, plus :data:`COMMON_OBJECTS`, minus what the query itself names
  (the eraser in "What is under the eraser?" is where, not what);
* **text goals** (``kind="text"``, Tasks IV and VI) are matched on the word
  itself as a whole token, case-insensitively and mirror-insensitively (the
  word spelled backwards counts: a text seen in a mirror); letters spelled
  out one by one ("R O B O T") are joined. The robot's own name as the
  prompts give it ("the robot", "Franka Panda") is an echo of the prompt,
  not a reading, unless written in capitals or quotes as a reading would be.

Measured on the labelled answer set of the tests (``tests/tasks/answer_set.py``)
by ``benchmarks/bench_grader.py``, which prints the confusion matrix.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Literal

VerdictName = Literal["correct", "wrong", "ambiguous"]
VERDICTS: tuple[VerdictName, ...] = ("correct", "wrong", "ambiguous")

#: words that negate what follows them in the same clause
NEGATORS = frozenset({"not", "no", "never", "neither", "nor", "without", "none", "cannot", "isnt", "arent"})
#: phrases that state uncertainty: with the goal named, the answer is ambiguous
HEDGES = (
    "maybe", "perhaps", "possibly", "probably", "likely", "might", "may be", "could be", "could also",
    "not sure", "unsure", "uncertain", "not certain", "can not tell", "can not be sure", "hard to tell",
    "hard to say", "difficult to tell", "difficult to say", "i think", "i believe", "i guess", "guess",
    "kind of", "sort of", "something like", "similar to", "or so", "either", "or something", "looks like it could",
    "hard to read", "hard to see", "difficult to read", "difficult to see", "barely", "hardly", "not clearly",
)
#: words before an object that make it a place, not an answer ("a strawberry in the mug")
LOCATIVES = frozenset({"in", "inside", "into", "within", "on", "onto", "under", "underneath", "beneath", "below",
                       "behind", "beside", "besides", "near", "by", "next", "above", "over", "between", "from"})
#: phrases that say the question cannot be answered (alone: wrong; beside the goal: ambiguous)
INABILITY = (
    "can not see", "can not read", "can not identify", "can not determine", "can not make out", "can not answer",
    "can not be seen", "can not be read", "can not be determined", "unable", "not visible", "not readable",
    "not legible", "illegible", "unreadable", "too small", "too blurry", "too dark", "blurry", "do not know",
    "unknown", "no idea", "not clear", "unclear", "nothing", "empty", "no text", "no object", "impossible",
    "not possible", "not shown", "not enough", "could not", "can not",
)
#: how the prompts name the robot ("Franka Panda robotic manipulator"): a text answer that only echoes
#: these has read nothing (kept when written in capitals, as a reading of the printed word would be)
PROMPT_ECHOES = tuple(re.compile(p, re.IGNORECASE) for p in (
    r"\bfranka(?:\s+emika)?(?:\s+panda)?(?:\s+robot(?:ic)?)?(?:\s+(?:arm|manipulator|gripper))?\b",
    r"\b(?:the|a|this|our|my|your)\s+(?:panda\s+)?robot(?:ic)?(?:\s+(?:arm|manipulator|gripper))?\b",
    r"\bpanda\s+(?:robot|arm|manipulator|gripper)\b",
    r"\brobot(?:ic)?\s+(?:arm|manipulator|gripper)\b",
    r"\brobot(?=\s+(?:can ?not|can'?t|could ?not|couldn'?t|is unable|was unable|does not|doesn'?t|did not)\b)",
))
ECHO_WORDS = ("robot", "panda", "franka")
#: objects that are neither accepted nor rejected by any task but that an answer may name instead
COMMON_OBJECTS = (
    "nail", "bolt", "nut", "washer", "coin", "key", "battery", "pen", "pencil", "marker", "cable", "wire",
    "charger", "sd card", "memory card", "chip", "button", "ring", "clip", "rubber band", "eraser", "block",
    "brick", "lego", "tin", "cup", "mug", "book", "stone", "pebble", "marble", "bead", "cherry",
    "raspberry", "tomato", "grape", "apple", "candy", "screwdriver", "envelope", "phone", "sponge", "dice",
    "ball", "spoon", "fork",
)
LEADING = re.compile(r"^(a|an|the|some)\s+")


@dataclass(frozen=True)
class Verdict:
    """One grader's verdict on one answer: ``verdict`` (correct, wrong, ambiguous), which grader, and why."""

    verdict: VerdictName
    reason: str
    grader: str = "rules"
    answer: str | None = None  # the answer graded

    @property
    def correct(self) -> bool:
        return self.verdict == "correct"

    def to_dict(self) -> dict:
        return asdict(self)


def normalise(text: str) -> str:
    """Lower case, accents and punctuation stripped, single spaces, leading articles dropped."""
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    text = re.sub(r"[^a-z0-9]+", " ", text.lower()).strip()
    return LEADING.sub("", text)


def _ascii(text: str) -> str:
    return unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()


def _expand(text: str) -> str:
    """Lower case, contractions expanded, '/' and '&' read as words."""
    t = _ascii(text).lower().replace("\u2019", "'")
    t = re.sub(r"\bcan'?t\b|\bcannot\b", "can not", t)
    t = re.sub(r"\bwon'?t\b", "will not", t)
    t = re.sub(r"n't\b", " not", t)
    t = re.sub(r"\b(it|that|there|what)'s\b", r"\1 is", t)
    t = re.sub(r"'(re|m|ve|ll|d)\b", "", t)
    t = t.replace("/", " or ").replace("&", " and ").replace("'", " ")
    return t


def _clauses(text: str) -> list[list[str]]:
    """Token lists, one per clause (punctuation, and "but" / "rather" / "instead" / "though" end a clause)."""
    parts = re.split(r"[.,;:!?()\[\]\"\n]+|\b(?:but|rather|instead|though|although|however|whereas)\b", text)
    return [toks for p in parts if (toks := re.findall(r"[a-z0-9]+", p))]


def _stem(token: str) -> str:
    if len(token) > 3 and token.endswith("ies"):
        return token[:-3] + "y"
    if len(token) > 3 and token.endswith(("ches", "shes", "xes", "sses")):
        return token[:-2]
    if len(token) > 3 and token.endswith("s") and not token.endswith("ss"):
        return token[:-1]
    return token


def _phrase(text: str, stem: bool) -> tuple[str, ...]:
    toks = normalise(_expand(text)).split()
    return tuple(_stem(t) for t in toks) if stem else tuple(toks)


def _contains(tokens: list[str], phrase: tuple[str, ...]) -> bool:
    n = len(phrase)
    return any(tuple(tokens[i:i + n]) == phrase for i in range(len(tokens) - n + 1))


@dataclass(frozen=True)
class _Mention:
    kind: str  # accepted | rejected | vague | other
    phrase: tuple[str, ...]
    negated: bool
    place: bool = False  # after "in", "on", "next to"...: where the answer is, not what


def _mentions(clauses: list[list[str]], lexicon: dict[tuple[str, ...], str]) -> list[_Mention]:
    """Known phrases in each clause, longest first and not overlapping; negated when a negator precedes them."""
    by_length = sorted(lexicon, key=len, reverse=True)
    found: list[_Mention] = []
    for tokens in clauses:
        taken = [False] * len(tokens)
        hits: list[tuple[int, tuple[str, ...]]] = []
        for phrase in by_length:
            n = len(phrase)
            for i in range(len(tokens) - n + 1):
                if tuple(tokens[i:i + n]) == phrase and not any(taken[i:i + n]):
                    taken[i:i + n] = [True] * n
                    hits.append((i, phrase))
        for i, phrase in sorted(hits):
            negated = any(t in NEGATORS for t in tokens[:i])
            place = any(t in LOCATIVES for t in tokens[max(0, i - 4):i])
            found.append(_Mention(lexicon[phrase], phrase, negated, place))
    return found


def _flags(flat: list[str], said: str = "") -> tuple[list[str], list[str]]:
    hedges = [h for h in HEDGES if _contains(flat, tuple(h.split()))] + (["?"] if "?" in said else [])
    hedges += re.findall(r"\w+-like\b", said.lower())  # "a strawberry-like fruit" resembles one
    unable = [u for u in INABILITY if _contains(flat, tuple(u.split()))]
    return hedges, unable


def grade(reply: str | None, accepted: Iterable[str], rejected: Iterable[str] = (), vague: Iterable[str] = (),
          *, kind: Literal["object", "text"] = "object", others: Iterable[str] = (), query: str = "") -> Verdict:
    """The rule grader's verdict on ``reply`` (the answer field) for a goal with these phrasings.

    ``accepted``: the answer and its paraphrases; ``rejected``: near-misses
    that must fail; ``vague``: phrasings too unspecific to count;
    ``others``: names of other objects an answer may list beside the goal;
    ``query``: the question, whose own objects are not "other objects".
    """
    said = (reply or "").strip()
    if not said:
        return Verdict("wrong", "no answer given", answer=reply)
    judge = (lambda text: _grade_text(text, tuple(accepted), tuple(rejected))) if kind == "text" else \
        (lambda text: _grade_object(text, tuple(accepted), tuple(rejected), tuple(vague), tuple(others), query))
    full = judge(said)
    head, rest = _head(said)
    if full.correct or not rest:
        return full
    first = judge(head)
    if first.correct and not _unsettles(rest, rejected):
        return Verdict("correct", f"{first.reason} (in its first sentence; the rest describes it)", answer=said)
    return full


def _head(said: str) -> tuple[str, str]:
    """The answer's first sentence (to ". ", ": " or a line end, outside brackets and quotes) and the rest.

    Models answer "Spanish. The underside reads ..." or "A USB flash drive (USB
    stick): a dark-blue stick ...": the first sentence is the answer, the rest
    describes what was seen.
    """
    depth, quote = 0, ""
    for i, ch in enumerate(said):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"\u201c":
            quote = "\"" if ch == "\"" else "\u201d"
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(0, depth - 1)
        elif depth == 0 and (ch == "\n" or (ch in ".:;" and said[i + 1:i + 2] in (" ", "\n"))):
            return said[:i].strip(), said[i + 1:].strip()
    return said, ""


def _unsettles(rest: str, rejected: Iterable[str]) -> bool:
    """Whether the explanation after a correct first sentence takes it back: a hedge, a doubt, a "no".

    A near-miss word there is no alternative answer: "a grey metal USB
    connector at its far end" describes the pen drive.
    """
    flat = [t for c in _clauses(_expand(rest)) for t in c]
    hedges, unable = _flags(flat, rest)
    return bool(hedges or unable or any(t in NEGATORS for t in flat[:3]))


def _grade_object(said, accepted, rejected, vague, others, query) -> Verdict:
    text = _expand(said)
    clauses = [[_stem(t) for t in c] for c in _clauses(text)]
    flat = [t for c in clauses for t in c]
    query_tokens = set(_phrase(query, stem=True))
    lexicon: dict[tuple[str, ...], str] = {}
    written: dict[tuple[str, ...], str] = {}
    for kind, phrases in (("other", others), ("vague", vague), ("rejected", rejected), ("accepted", accepted)):
        for p in phrases:
            key = _phrase(p, stem=True)
            if key and not (kind == "other" and set(key) <= query_tokens):
                if lexicon.get(key) != kind:
                    written[key] = normalise(p)
                lexicon[key] = kind  # later kinds win: accepted over rejected over vague over other
    mentions = _mentions(clauses, lexicon)
    hedges, unable = _flags(flat, said)
    answer_keys = [k for k, v in lexicon.items() if v == "accepted"]
    alternatives = any("or" in c and any(_contains(c, k) for k in answer_keys) for c in clauses)
    pos = {k: sorted({written[m.phrase] for m in mentions if m.kind == k and not m.negated
                      and not (m.place and k in ("other", "rejected"))})
           for k in ("accepted", "rejected", "vague", "other")}
    negated = sorted({written[m.phrase] for m in mentions if m.kind == "accepted" and m.negated})
    if not pos["accepted"]:
        if pos["rejected"]:
            return Verdict("wrong", f"names a near-miss ({', '.join(pos['rejected'])}), not the answer", answer=said)
        if negated:
            return Verdict("wrong", f"negates the answer ({', '.join(negated)})", answer=said)
        if unable:
            return Verdict("wrong", f"says it cannot answer ({unable[0]!r})", answer=said)
        if pos["other"]:
            return Verdict("wrong", f"names something else ({', '.join(pos['other'])})", answer=said)
        if pos["vague"]:
            return Verdict("ambiguous", f"too vague to count ({', '.join(pos['vague'])}): it names no single thing",
                           answer=said)
        return Verdict("wrong", "does not name the answer", answer=said)
    named = ", ".join(pos["accepted"])
    besides = pos["rejected"] + pos["other"]
    if besides:
        how = "offers alternatives" if alternatives or hedges else "names several objects"
        return Verdict("ambiguous", f"{how}: {named} beside {', '.join(besides)}", answer=said)
    if alternatives and (len(pos["accepted"]) < 2 or pos["vague"]):
        return Verdict("ambiguous", f"offers alternatives: {named} or something else", answer=said)
    if hedges or unable:
        return Verdict("ambiguous", f"names {named} but hedges ({(hedges + unable)[0]!r})", answer=said)
    return Verdict("correct", f"names {named}", answer=said)


def _drop_echo(m: re.Match) -> str:
    """An echo of the prompt's name for the robot is dropped, unless its word is in capitals (a reading)."""
    kept = [w for w in re.findall(r"[A-Za-z]+", m.group(0)) if w.lower() in ECHO_WORDS and w.isupper()]
    return f" {' '.join(kept)} " if kept else " "


def _grade_text(said, accepted, rejected) -> Verdict:
    words = {normalise(a).replace(" ", "") for a in accepted}
    words |= {w[::-1] for w in words}  # mirror-insensitive: the word spelled backwards
    raw = _ascii(said)
    quoted = [q for pair in re.findall(r"\"([^\"]+)\"|'([^']+)'|\u201c([^\u201d]+)\u201d", said) for q in pair if q]
    shouting = raw.upper() == raw
    capitals = [] if shouting else re.findall(r"\b[A-Z]{2,}\b", raw)
    # an echo of the prompt is dropped unless written as a reading (capitals or quotes)
    text = raw
    for echo in PROMPT_ECHOES:
        text = echo.sub(_drop_echo, text)
    text = _expand(text)
    text = re.sub(r"\b((?:[a-z] ){2,}[a-z])\b", lambda m: m.group(1).replace(" ", ""), text)  # R O B O T
    clauses = _clauses(text)
    flat = [t for c in clauses for t in c]
    hedges, unable = _flags(flat, said)
    alternatives = any("or" in c and any(t in words for t in c) for c in clauses)  # "EAGLE or EAGEL"
    hit, negated, said_not = False, False, set()
    for tokens in clauses:
        for i, t in enumerate(tokens):
            if any(x in NEGATORS for x in tokens[:i]):
                said_not.add(t)
            if t in words:
                if t in said_not:
                    negated = True
                else:
                    hit = True
    target = normalise(accepted[0]).replace(" ", "").upper()
    near = {normalise(r).replace(" ", "") for r in rejected} - words
    candidates = {normalise(c).replace(" ", "") for c in quoted + capitals} - words - {""} - said_not
    candidates -= {w for w in candidates if w in ECHO_WORDS and w not in {t for c in clauses for t in c}}
    named_rejected = sorted(w for w in near - said_not if any(w in c for c in clauses))
    if not hit:
        if negated:
            return Verdict("wrong", f"negates the word {target}", answer=said)
        if named_rejected or candidates:
            read = sorted(set(named_rejected) | candidates)
            return Verdict("wrong", f"reads another word ({', '.join(w.upper() for w in read)}), not {target}",
                           answer=said)
        if unable:
            return Verdict("wrong", f"says it cannot read the text ({unable[0]!r})", answer=said)
        return Verdict("wrong", f"does not give the word {target}", answer=said)
    others = sorted(set(named_rejected) | candidates)
    if others:
        how = "offers alternatives" if alternatives or hedges else "gives several words"
        return Verdict("ambiguous", f"{how}: {target} beside {', '.join(w.upper() for w in others)}", answer=said)
    if alternatives:
        return Verdict("ambiguous", f"offers alternatives: {target} or something else", answer=said)
    if hedges or unable:
        return Verdict("ambiguous", f"gives {target} but hedges ({(hedges + unable)[0]!r})", answer=said)
    return Verdict("correct", f"reads the word {target}", answer=said)
