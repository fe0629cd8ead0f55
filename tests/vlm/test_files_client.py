"""``files:DIR``: request folders, an atomic reply, re-asks, resume over the same folder, errors."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from PIL import Image
from pydantic import BaseModel, Field

from tests.readers import FakeQuestion, Reader, push_options, scene_image
from zsip.vlm import Message, call_structured_result, make_vlm
from zsip.vlm.errors import VLMError
from zsip.vlm.files_client import FilesVLM, ReaderTimeout, split_options

OPTIONS = {"push_line": ["P1", "P2", "P3"]}


class PushPick(BaseModel):
    thought: str = Field("", title="Thought")
    push_line: str = Field(title="Push line")


def request(seed: int = 0) -> list[Message]:
    return [
        Message.system("You are a robot's eyes. Reply in the format asked for."),
        Message.user("RGB image:", scene_image(seed), "Push lines image:", scene_image(seed + 1),
                     "Choose a push line.\n- Thought: ...\n- Push line: PN"),
    ]


def question() -> FakeQuestion:
    from zsip.vlm.structured import schema_for

    return FakeQuestion("push", options={"push_line": push_options()},
                        schema=schema_for(PushPick, OPTIONS).schema, images=["RGB image:", "Push lines image:"])


def ask(vlm, seed: int = 0, **kw):
    return call_structured_result(vlm, request(seed), PushPick, valid_options=OPTIONS, question=question(), **kw)


def test_a_request_becomes_a_folder_and_the_reply_is_read(tmp_path):
    vlm = make_vlm(f"files:{tmp_path}")
    assert isinstance(vlm, FilesVLM) and vlm.supports_json_schema and vlm.settings.timeout_s == 1800
    with Reader(tmp_path, lambda d, q: json.dumps({"thought": "the eraser's long side", "push_line": "P2"})) as r:
        got = ask(vlm)
    assert got.value.push_line == "P2" and got.reasks == 0 and r.seen == ["000"]
    d = tmp_path / "000"
    names = {p.name for p in d.iterdir()}
    assert {"prompt.md", "question.json", "request.json", "ready", "reply.txt", "img1.png", "img2.png"} <= names
    assert "reply.tmp" not in names and not any(n.endswith(".part") for n in names)
    prompt = (d / "prompt.md").read_text()
    assert prompt.index("## system") < prompt.index("## user")
    assert prompt.index("RGB image:") < prompt.index("(img1.png)") < prompt.index("Push lines image:") \
        < prompt.index("(img2.png)") < prompt.index("Choose a push line.")
    assert "![image 2: Push lines image:](img2.png)" in prompt
    assert np.array_equal(np.asarray(Image.open(d / "img2.png").convert("RGB")), scene_image(1))
    q = json.loads((d / "question.json").read_text())
    assert q["kind"] == "push" and q["request"] == "000"
    assert [o["id"] for o in q["options"]["push_line"]] == ["P1", "P2", "P3"]
    assert q["options"]["push_line"][0]["meaning"]["start"] == [0.4, 0.01, 0.02]
    assert q["schema"]["properties"]["push_line"]["enum"] == ["P1", "P2", "P3"]
    assert q["images"] == ["RGB image:", "Push lines image:"] and "push_line" in q["reply_format"]
    assert len(json.loads((d / "request.json").read_text())["sha256"]) == 64
    assert (tmp_path / "README.txt").is_file()


def test_ready_is_written_last(tmp_path):
    """The reader sees the folder only once it is complete: every other file is older than ``ready``."""
    vlm = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: "- Push line: P1"):
        ask(vlm)
    d = tmp_path / "000"
    ready = (d / "ready").stat().st_mtime_ns
    for name in ("prompt.md", "question.json", "request.json", "img1.png", "img2.png"):
        assert (d / name).stat().st_mtime_ns <= ready


def test_a_request_without_a_question_is_free_with_the_callers_schema(tmp_path):
    vlm = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: "- Thought: left\n- Push line: P3"):
        got = call_structured_result(vlm, request(), PushPick, valid_options=OPTIONS)
    assert got.value.push_line == "P3"
    q = json.loads((tmp_path / "000" / "question.json").read_text())
    assert q["kind"] == "free" and q["options"] == {} and q["images"] == ["image 1", "image 2"]
    assert q["schema"]["properties"]["push_line"]["enum"] == ["P1", "P2", "P3"]
    with Reader(tmp_path, lambda d, q: "It is a box of paper clips."):
        assert vlm.complete("What is under the eraser?").text == "It is a box of paper clips."
    q = json.loads((tmp_path / "001" / "question.json").read_text())
    assert q["kind"] == "free" and q["schema"] is None and q["reply_format"] == "free text, as the prompt asks"


def test_the_reply_is_taken_only_once_renamed(tmp_path):
    vlm = FilesVLM(tmp_path, poll_s=0.02)
    done = threading.Event()

    def slow_reader():
        d = tmp_path / "000"
        while not (d / "ready").is_file():
            time.sleep(0.01)
        with open(d / "reply.tmp", "w") as f:
            f.write('{"thought": "half a re')  # a reader still writing: the provider must not read this
            f.flush()
            time.sleep(0.5)
            f.write('ply", "push_line": "P1"}')
        (d / "reply.tmp").rename(d / "reply.txt")
        done.set()

    t = threading.Thread(target=slow_reader, daemon=True)
    t.start()
    got = ask(vlm)
    t.join(5)
    assert done.is_set() and got.value.push_line == "P1" and got.reasks == 0
    assert not (tmp_path / "001").exists()


def test_a_malformed_reply_is_re_asked_in_the_next_folder(tmp_path):
    replies = iter(["I would push it somewhere.", json.dumps({"push_line": "P9"}), "- Push line: P3"])
    vlm = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: next(replies)) as r:
        got = ask(vlm)
    assert got.value.push_line == "P3" and got.reasks == 2 and r.seen == ["000", "001", "002"]
    second = (tmp_path / "001" / "prompt.md").read_text()
    assert "## assistant" in second and "I would push it somewhere." in second and "could not be used" in second
    third = (tmp_path / "002" / "prompt.md").read_text()
    assert "'P9' was not offered" in third
    assert json.loads((tmp_path / "002" / "question.json").read_text())["kind"] == "push"


def test_a_rerun_over_the_same_folder_asks_nothing_new(tmp_path):
    replies = iter(["no idea", "- Push line: P2", "- Push line: P1"])
    first = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: next(replies)):
        a1, b1 = ask(first, 0), ask(first, 5)
    assert first.requests_made == 3
    before = sorted(p.name for p in tmp_path.iterdir())

    again = FilesVLM(tmp_path, timeout_s=2.0)  # no reader now: a new request would time out
    a2, b2 = ask(again, 0), ask(again, 5)
    assert (a2.value, a2.reasks, b2.value) == (a1.value, a1.reasks, b1.value)
    assert again.requests_made == 0 and again.replies_reused == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_request_that_went_another_way_gets_a_new_folder_and_old_ones_stay(tmp_path):
    first = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: "- Push line: P2"):
        ask(first, 0)
    old = (tmp_path / "000" / "reply.txt").read_text()
    other = FilesVLM(tmp_path)
    with Reader(tmp_path, lambda d, q: "- Push line: P3"):
        got = ask(other, 7)  # other images: another request
    assert got.value.push_line == "P3" and other.requests_made == 1
    assert (tmp_path / "000" / "reply.txt").read_text() == old and (tmp_path / "001" / "reply.txt").is_file()


def test_an_unanswered_folder_is_waited_on_again_by_a_rerun(tmp_path):
    with pytest.raises(ReaderTimeout):
        ask(FilesVLM(tmp_path, timeout_s=0.3))
    assert (tmp_path / "000" / "ready").is_file() and not (tmp_path / "000" / "reply.txt").exists()
    with Reader(tmp_path, lambda d, q: "- Push line: P1"):
        again = FilesVLM(tmp_path)
        assert ask(again).value.push_line == "P1"
    assert again.requests_made == 0 and not (tmp_path / "001").exists()


def test_the_time_out_names_the_folder_and_is_not_retried(tmp_path):
    vlm = make_vlm(f"files:{tmp_path}?timeout=0.4")
    assert vlm.settings.timeout_s == 0.4 and vlm.spec == f"files:{tmp_path}?timeout=0.4"
    with pytest.raises(ReaderTimeout) as ei:
        ask(vlm)
    msg = str(ei.value)
    assert str(tmp_path / "000" / "reply.txt") in msg and "0.4 s" in msg and "timeout=SECONDS" in msg
    assert not ei.value.retryable and sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["000"]


@pytest.mark.parametrize("how", ["a file", "under a file"])
def test_a_folder_that_cannot_be_written_is_a_clear_error(tmp_path, how):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    target = blocker if how == "a file" else blocker / "requests"
    with pytest.raises(VLMError) as ei:
        make_vlm(f"files:{target}")
    msg = str(ei.value)
    assert str(target) in msg and "cannot write request folders" in msg and "choose another DIR" in msg


def test_spec_options_and_malformed_strings():
    assert split_options("runs/r?timeout=60&poll=0.5") == ("runs/r", {"timeout_s": 60.0, "poll_s": 0.5})
    assert split_options("odd?dir/name") == ("odd?dir/name", {})
    from zsip.vlm.errors import VLMSpecError

    with pytest.raises(VLMSpecError, match="files:DIR"):
        make_vlm("files:")
