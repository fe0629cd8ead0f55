"""The response cache: keyed by client and request (image bytes included), free hits, the cassette format,
corrupt or foreign files skipped with a warning, shared by processes, intact after a kill."""

from __future__ import annotations

import json
from multiprocessing import get_context

import numpy as np
import pytest

from tests.scripted import Scripted
from zsip.vlm import CachedVLM, Message, ResponseCache, callstats, make_vlm
from zsip.vlm.cache import CACHE_VERSION, cache_file


class Counting(Scripted):
    """Scripted, with a name and settings the cache must tell apart."""

    provider = "counting"

    def __init__(self, replies, model="counting", **settings):
        super().__init__(replies)
        self.model, self.spec = model, f"counting:{model}"
        for k, v in settings.items():
            setattr(self.settings, k, v)


def image(value: int) -> np.ndarray:
    img = np.zeros((24, 32, 3), np.uint8)
    img[4:9, 4:9] = value
    return img


def ask(vlm, text="What is under the eraser?", img=None):
    parts = [text] + ([vlm.encode_image(img)] if img is not None else [])
    return vlm.complete([Message.system("You are a robot."), Message.user(*parts)])


def test_a_second_run_is_answered_from_the_cache_free_and_without_the_model(tmp_path):
    first = Counting(["- Answer: a red block", "- Output: go"])
    a = CachedVLM(first, tmp_path)
    r1, r2 = ask(a, img=image(200)), ask(a, "Push which line?", image(200))
    assert (r1.text, r2.text) == ("- Answer: a red block", "- Output: go") and not r1.cached
    second = Counting([])  # would fail if asked
    b = CachedVLM(second, tmp_path)
    with callstats.collect() as stats:
        h1, h2 = ask(b, img=image(200)), ask(b, "Push which line?", image(200))
    assert (h1.text, h2.text) == (r1.text, r2.text) and h1.cached and h2.cached
    assert second.requests == [] and stats.cache_hits == 2 and stats.model_calls == 0
    totals = second.usage.totals()
    assert totals.calls == 2 and totals.cached_calls == 2 and totals.cost_usd == 0.0
    assert totals.input_tokens == first.usage.totals().input_tokens  # the recorded tokens count
    assert h1.latency_s == 0.0 and h1.usage == r1.usage


def test_the_key_covers_image_bytes_settings_and_the_client(tmp_path):
    one = tmp_path / "one.jsonl"  # every client in one file: only the key tells them apart
    CachedVLM(Counting(["first"]), one).complete([Message.user("Q", image(200))])
    misses = [
        (Counting(["other image"]), image(201)),  # one pixel value differs
        (Counting(["hot"], temperature=0.7), image(200)),
        (Counting(["short"], max_tokens=64), image(200)),
        (Counting(["seeded"], seed=3), image(200)),
        (Counting(["other model"], model="bigger"), image(200)),
    ]
    for inner, img in misses:
        cached = CachedVLM(inner, one)
        cached.complete([Message.user("Q", img)])
    replies = [inner.replies for inner, _ in misses]
    assert replies == [[]] * len(misses)  # every one of them asked its model
    again = CachedVLM(Counting([]), one)
    assert again.complete([Message.user("Q", image(200))]).text == "first"


def test_a_request_asked_twice_in_an_episode_replays_in_order_then_asks(tmp_path):
    a = CachedVLM(Counting(["one", "two"]), tmp_path)
    assert [ask(a).text, ask(a).text] == ["one", "two"]
    b = CachedVLM(Counting(["three"]), tmp_path)  # the next episode
    assert [ask(b).text, ask(b).text, ask(b).text] == ["one", "two", "three"]
    assert len(ResponseCache.at(cache_file(tmp_path, "counting:counting"))) == 3


def test_the_cache_is_a_cassette_a_replay_answers_from(tmp_path):
    a = CachedVLM(Counting(["- Answer: EAGLE"]), tmp_path)
    ask(a, img=image(9))
    path = cache_file(tmp_path, a.spec)
    rec = json.loads(path.read_text().splitlines()[0])
    assert rec["cache_v"] == CACHE_VERSION and rec["key"] and rec["content_key"] and rec["reply"]["text"]
    assert "data_b64" not in path.read_text()  # images as hashes, never pixels
    replay = make_vlm(f"replay:{path}")
    assert ask(replay, img=image(9)).text == "- Answer: EAGLE"


def test_make_vlm_caches_a_model_but_not_a_replay_or_a_person(tmp_path):
    a = CachedVLM(Counting(["x"]), tmp_path)
    ask(a)
    cached = make_vlm(f"replay:{cache_file(tmp_path, a.spec)}", cache=tmp_path)
    assert not isinstance(cached, CachedVLM)


def test_corrupt_lines_are_skipped_with_a_warning_and_a_torn_line_is_cut(tmp_path, caplog):
    a = CachedVLM(Counting(["kept", "second"]), tmp_path)
    ask(a, "one")
    path = cache_file(tmp_path, a.spec)
    good = path.read_text()
    rec = json.loads(good)
    tampered = dict(rec, reply=dict(rec["reply"], text="forged"))  # the checksum no longer matches
    foreign = dict(rec, cache_v=CACHE_VERSION + 1)
    path.write_text(good + "{not json\n" + json.dumps(tampered) + "\n" + json.dumps(foreign) + "\n"
                    + '{"v": 1, "key": "cut by a ki')  # a line the kill left without its end
    ResponseCache._open.clear()
    with caplog.at_level("WARNING"):
        b = CachedVLM(Counting(["new"]), tmp_path)
        assert ask(b, "one").text == "kept"  # never "forged"
    assert "skipped 2 corrupt line(s) and 1 from another version" in caplog.text
    ask(b, "two")  # a write cuts the torn line off first
    lines = path.read_text().splitlines()
    assert len(lines) == 5 and json.loads(lines[0]) == rec and json.loads(lines[-1])["reply"]["text"] == "new"
    assert "cut by a ki" not in path.read_text()


def test_a_file_from_another_version_is_moved_aside_never_trusted(tmp_path, caplog):
    path = tmp_path / "old.jsonl"
    path.write_text(json.dumps({"v": 1, "cache_v": 0, "cache_key": "k", "reply": {"text": "old"}}) + "\n")
    with caplog.at_level("WARNING"):
        cache = ResponseCache(path)
    assert len(cache) == 0 and not path.exists()
    assert [p.name.startswith("old.jsonl.skipped-") for p in tmp_path.iterdir()] == [True]
    assert "no usable record" in caplog.text
    a = CachedVLM(Counting(["fresh"]), cache)
    assert ask(a).text == "fresh" and path.is_file()


def _writer(path: str, tag: str, n: int) -> None:
    vlm = CachedVLM(Counting([f"{tag}{i}" for i in range(n)]), path)
    for i in range(n):
        ask(vlm, f"{tag} question {i}")


def test_processes_share_one_file_and_see_each_others_replies(tmp_path):
    path = tmp_path / "shared.jsonl"
    ctx = get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(str(path), tag, 15)) for tag in ("a", "b", "c")]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0]
    lines = path.read_text().splitlines()
    assert len(lines) == 45 and all(json.loads(x)["cache_key"] for x in lines)
    reader = CachedVLM(Counting([]), ResponseCache(path))
    assert ask(reader, "b question 7").text == "b7"


@pytest.mark.parametrize("broken", ["", "\n\n", "garbage without end"])
def test_an_empty_or_garbage_file_is_no_error(tmp_path, broken):
    path = tmp_path / "c.jsonl"
    path.write_text(broken)
    a = CachedVLM(Counting(["ok"]), ResponseCache(path))
    assert ask(a).text == "ok"
    assert json.loads(path.read_text().splitlines()[-1])["reply"]["text"] == "ok"


class Noisy(Counting):
    """A client whose replies are not a function of the request (a noisy oracle's): it says so."""

    def cache_identity(self):
        return None


def test_a_client_whose_replies_are_not_a_function_of_the_key_is_never_cached(tmp_path):
    a = CachedVLM(Noisy(["draw 1", "draw 2"]), tmp_path)
    assert [ask(a).text, ask(a).text] == ["draw 1", "draw 2"]  # each its own draw, none repeated
    b = CachedVLM(Noisy(["draw 3"]), tmp_path)  # the next episode asks afresh too
    assert ask(b).text == "draw 3"
    assert not cache_file(tmp_path, a.spec).exists()


def test_the_oracle_is_cached_only_with_a_latency_and_no_noise_and_keyed_by_its_scene(tmp_path):
    from types import SimpleNamespace

    from zsip.oracle.reasoner import OracleVLM
    from zsip.types import Pose
    from zsip.vlm.cache import identity

    def scene(seed, x=0.1):
        return SimpleNamespace(task=SimpleNamespace(id="task1"), seed=seed,
                               initial_poses={"eraser": Pose((x, 0.0, 0.02)), "paper": Pose((0.4, 0.1, 0.0))})

    assert not isinstance(make_vlm("oracle", cache=tmp_path), CachedVLM)  # it costs nothing: nothing to save
    assert not isinstance(make_vlm("oracle", noise=0.3, latency_s=0.01, cache=tmp_path), CachedVLM)
    assert isinstance(make_vlm("oracle", latency_s=0.01, scene=scene(0), cache=tmp_path), CachedVLM)
    keys = {json.dumps(identity(OracleVLM(latency_s=0.01, seed=s.seed, scene=s), 0.0, 512), sort_keys=True)
            for s in (scene(0), scene(1), scene(0, x=0.2), scene(0))}
    assert len(keys) == 3  # another seed, another layout (clutter): another key; the same scene: the same
