"""``human``: a person at a real headless Chromium answers on the page served on 127.0.0.1."""

from __future__ import annotations

import json
import threading
import urllib.request
from typing import Literal

import pytest
from pydantic import BaseModel, Field

from tests.readers import FakeQuestion, chromium, non_blank, open_page, push_options, scene_image, wait_for
from zsip.vlm import Message, call_structured_result, make_vlm
from zsip.vlm.errors import VLMError
from zsip.vlm.files_client import ReaderTimeout
from zsip.vlm.human import HumanVLM, form_of, reply_from_form
from zsip.vlm.structured import schema_for


class PushPick(BaseModel):
    thought: str = Field("", title="Thought")
    push_line: str = Field(title="Push line")


class GraspPick(BaseModel):
    thought: str = Field("", title="Thought")
    keypoint: str = Field(title="Keypoint")
    place: tuple[float, float] = Field(title="Place")


class Verdict(BaseModel):
    objects: list[str] = Field(default_factory=list, title="Objects")
    thought: str = Field("", title="Thought")
    target_object: str | None = Field(None, title="Target Object")
    action: str | None = Field(None, title="Action")
    output: Literal["go", "stop"] = Field(title="Output")
    answer: str | None = Field(None, title="Answer")


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture
def human():
    vlm = make_vlm("human:?timeout=60")
    assert isinstance(vlm, HumanVLM) and vlm.url.startswith("http://127.0.0.1:")
    yield vlm
    vlm.server.stop()


class Asking:
    """``call_structured_result`` in a thread (the page blocks it until the person submits)."""

    def __init__(self, vlm, messages, model, **kw):
        self.result = self.error = None
        self._t = threading.Thread(target=self._run, args=(vlm, messages, model), kwargs=kw, daemon=True)
        self._t.start()

    def _run(self, *args, **kw):
        try:
            self.result = call_structured_result(*args, **kw)
        except BaseException as exc:  # noqa: BLE001 - checked by the test
            self.error = exc

    def join(self):
        self._t.join(30)
        assert not self._t.is_alive(), "the provider is still waiting"
        if self.error:
            raise self.error
        return self.result


def push_request():
    return [Message.system("You choose push lines."),
            Message.user("RGB image:", scene_image(0), "Push lines image:", scene_image(1),
                         "You are currently at time step: 2.\nOutcome: the eraser moved 4 cm left.\nChoose a push line.")]


def open_question(page, vlm, n):
    wait_for(lambda: (vlm.server.current() or None) and vlm.server.current().n == n, what=f"question {n}")
    page.goto(vlm.url)
    page.wait_for_selector("form#answer")


def submit(page, selector):
    with page.expect_navigation():
        page.click(selector)


def test_a_mark_clicked_on_the_image_is_the_reply(browser, human, tmp_path):
    opts = {"push_line": ["P1", "P2", "P3"]}
    q = FakeQuestion("push", options={"push_line": push_options()}, schema=schema_for(PushPick, opts).schema,
                     images=["RGB image:", "Push lines image:"])
    human.notify("step 2: the analyser chose push on the black eraser")
    asking = Asking(human, push_request(), PushPick, valid_options=opts, question=q)
    page, errors = open_page(browser)
    open_question(page, human, 1)
    assert page.locator("h1").inner_text() == "Question 1 · push"
    header = page.locator("header").inner_text()
    assert "time step 2" in header and "eraser moved 4 cm left" in header
    assert "analyser chose push" in page.locator("#notes").inner_text()
    assert page.locator("#images figure").count() == 2
    # the images are shown at their own size or larger, not as thumbnails
    box = page.locator("#images img").nth(1).bounding_box()
    assert box["width"] >= 320 and box["height"] >= 240
    assert page.locator(".mark").count() == 3 and page.locator("#images figure").nth(0).locator(".mark").count() == 0
    page.screenshot(path=str(tmp_path / "push.png"), full_page=True)
    non_blank(tmp_path / "push.png")
    mark = page.locator(".mark", has_text="P2")
    mark.click()
    assert page.locator("#opt-push_line-P2").is_checked() and "chosen" in mark.get_attribute("class")
    page.fill("#in-thought", "P2 pushes the eraser off the card")
    page.click("#submit")
    page.wait_for_selector("#waiting")
    got = asking.join()
    assert got.value.push_line == "P2" and got.value.thought.startswith("P2 pushes") and got.reasks == 0
    assert json.loads(got.reply.text) == {"thought": "P2 pushes the eraser off the card", "push_line": "P2"}
    page.screenshot(path=str(tmp_path / "waiting.png"), full_page=True)
    non_blank(tmp_path / "waiting.png", min_std=3.0)
    assert not errors, errors


def test_an_option_button_and_a_fractional_grid_place(browser, human, tmp_path):
    opts = {"keypoint": ["P1", "P2", "P3"]}
    q = FakeQuestion("grasp", options={"keypoint": push_options()},
                     fields={"place": {"type": "number", "note": "[x; y] on the grid, each 0 to 5", "min": 0, "max": 5}},
                     schema=schema_for(GraspPick, opts).schema, images=["Keypoints image:", "Grid image:"])
    msgs = [Message.user("Keypoints image:", scene_image(2), "Grid image:", scene_image(3), "Grasp and place.")]
    asking = Asking(human, msgs, GraspPick, valid_options=opts, question=q)
    page, errors = open_page(browser)
    open_question(page, human, 1)
    page.screenshot(path=str(tmp_path / "grasp.png"), full_page=True)
    non_blank(tmp_path / "grasp.png")
    page.click("label.option[for='opt-keypoint-P3']")
    assert page.locator(".mark.chosen").inner_text() == "P3"
    page.fill("input[name='place.0']", "3.5")
    page.fill("input[name='place.1']", "1.25")
    page.click("#submit")
    page.wait_for_selector("#waiting")
    got = asking.join()
    assert got.value.keypoint == "P3" and got.value.place == (3.5, 1.25)
    assert not errors, errors


def test_the_analysers_answer_typed_after_a_reply_that_was_re_asked(browser, human, tmp_path):
    actions = ["push", "grasp", "lift", "observe"]
    q = FakeQuestion("analyser", options={"action": [{"id": a, "note": f"the {a} action", "meaning": a} for a in actions]},
                     fields={"answer": {"type": "string", "note": "the answer (with Output: stop)"},
                             "target_object": {"type": "string", "note": "the object to act on (with Output: go)"}},
                     schema=schema_for(Verdict, {"action": actions}).schema, images=["RGB image:"])
    msgs = [Message.system("You are the Perception Analyser."),
            Message.user("RGB image:", scene_image(4), "Query: what is under the eraser?")]
    asking = Asking(human, msgs, Verdict, valid_options={"action": actions}, question=q)
    page, errors = open_page(browser)
    open_question(page, human, 1)
    page.screenshot(path=str(tmp_path / "analyser.png"), full_page=True)
    non_blank(tmp_path / "analyser.png")
    # first a reply the parser cannot use, typed in the free box: it comes back as a re-ask
    page.click("#write-yourself summary")
    page.fill("#in-raw", "I think it is a box")
    submit(page, "#submit-raw")  # the re-ask may already be on the page it lands on
    open_question(page, human, 2)
    assert "could not be used" in page.locator("#reask").inner_text()
    page.screenshot(path=str(tmp_path / "reask.png"), full_page=True)
    non_blank(tmp_path / "reask.png")
    page.click("label[for='in-output-2']")  # stop
    page.fill("#in-answer", "a box of paper clips")
    page.fill("#in-objects", "black eraser, box of paper clips")
    submit(page, "#submit")
    got = asking.join()
    assert got.reasks == 1 and got.value.output == "stop" and got.value.answer == "a box of paper clips"
    assert got.value.objects == ["black eraser", "box of paper clips"]
    assert got.replies[0].text == "I think it is a box"
    assert not errors, errors


def test_a_free_request_and_the_time_out(browser, human):
    box: dict = {}
    t = threading.Thread(target=lambda: box.setdefault("r", human.complete("Say hello.")), daemon=True)
    t.start()
    page, errors = open_page(browser)
    open_question(page, human, 1)
    page.fill("#in-raw", "hello")
    page.click("#submit")
    t.join(10)
    assert box["r"].text == "hello" and box["r"].provider == "human"
    slow = HumanVLM(human.server.port, timeout_s=0.3)
    assert slow.server is human.server  # one page per port in a process
    with pytest.raises(ReaderTimeout, match="within 0.3 s"):
        slow.complete("Nobody answers this.")
    assert human.server.current() is None
    assert not errors, errors


def test_a_stale_submission_is_refused_and_a_busy_port_is_a_clear_error(human):
    body = b"question=7&__raw__=late"
    req = urllib.request.Request(human.url + "answer", data=body, method="POST")
    with pytest.raises(urllib.error.HTTPError) as ei:
        urllib.request.urlopen(req, timeout=5)
    assert ei.value.code == 409
    from zsip.vlm.human import HumanServer

    with pytest.raises(VLMError, match=r"choose a free port with human:PORT"):
        HumanServer(human.server.port)


def test_the_reply_built_from_a_form_leaves_blank_fields_out():
    desc = {"options": {"push_line": push_options()}, "fields": {},
            "schema": schema_for(PushPick, {"push_line": ["P1", "P2", "P3"]}).schema}
    layout = form_of(desc)
    assert [g["name"] for g in layout["groups"]] == ["push_line"] and len(layout["marks"]) == 3
    assert json.loads(reply_from_form(desc, {"push_line": ["P1"], "thought": [""]})) == {"push_line": "P1"}
    assert reply_from_form(desc, {"__raw__": ["- Push line: P3"], "push_line": ["P1"]}) == "- Push line: P3"
