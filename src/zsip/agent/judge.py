"""Is an answer right? Normalised text first; sentence-embedding similarity as the fallback.

A reply is correct when, normalised (lower case, accents and punctuation
gone, leading articles dropped), it is or contains one of the accepted
phrasings as whole words. Otherwise it counts when its embedding (the
packaged all-MiniLM-L6-v2) has cosine similarity of at least
``EMBEDDING_THRESHOLD`` (0.80) with an accepted phrasing. Measured against
the benchmark's answers: paraphrases the text match misses score 0.81-0.99
("usb flash memory" for pen drive 0.81, "paperclips box" 0.99, "a strawberry
fruit" 0.93, "German language text" 0.84); wrong answers score at most 0.76
("a pen" against pen drive), most below 0.6 (another language 0.5-0.7).
"""

from __future__ import annotations

from zsip.tasks.base import Answer, normalise

EMBEDDING_THRESHOLD = 0.80


def answer_matches(expected: Answer, reply: str | None, threshold: float = EMBEDDING_THRESHOLD) -> bool:
    if not reply or not reply.strip():
        return False
    if expected.matches(reply):
        return True
    from zsip.embedding import embed

    said = embed(normalise(reply))
    return any(float(said @ embed(normalise(a))) >= threshold for a in expected.accepted)
