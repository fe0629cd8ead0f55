"""Helpers of the reader tests: a typed question as the agent's look (``describe()``), a ``files:`` reader
thread, and headless Chromium (Debian's ``/usr/bin/chromium`` driven by Playwright)."""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]


@dataclass
class FakeQuestion:
    """A question in the shape of ``zsip.vlm.base.Describable`` (what the agent's typed questions give)."""

    kind: str
    options: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    fields: dict[str, dict[str, Any]] = field(default_factory=dict)
    schema: dict[str, Any] | None = None
    images: list[str] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "options": self.options, "fields": self.fields, "schema": self.schema,
                "images": self.images}


def push_options(n: int = 3, image: int = 1) -> list[dict[str, Any]]:
    return [{"id": f"P{i}", "note": f"push line {i}", "meaning": {"start": [0.4, 0.01 * i, 0.02], "end": [0.5, 0.0, 0.02]},
             "image": image, "mark_px": [20.0 + 40 * i, 30.0 + 20 * i]} for i in range(1, n + 1)]


def scene_image(seed: int = 0, size=(240, 320)) -> np.ndarray:
    """A busy RGB picture (a gradient, noise and boxes): nothing like a blank page."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = np.linspace(40, 220, w, dtype=np.uint8)[None, :]
    img[..., 1] = np.linspace(200, 60, h, dtype=np.uint8)[:, None]
    img[..., 2] = rng.integers(0, 255, (h, w), dtype=np.uint8)
    img[40:90, 60:140] = (20, 20, 20)
    img[120:200, 180:260] = (250, 250, 40)
    return img


class Reader:
    """A thread that answers ``files:`` request folders: ``answer(folder, question) -> reply text``.

    Writes ``reply.tmp`` first, then renames it to ``reply.txt`` (the reader's side of the format).
    ``seen`` lists the folders it answered, in order.
    """

    def __init__(self, folder: Path, answer: Callable[[Path, dict], str | None], poll_s: float = 0.05):
        self.folder, self.answer, self.poll_s = Path(folder), answer, poll_s
        self.seen: list[str] = []
        self.errors: list[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Reader:  # noqa: PYI034
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        if self.errors:
            raise self.errors[0]

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                folders = sorted(p for p in self.folder.iterdir() if p.is_dir()) if self.folder.is_dir() else []
                for d in folders:
                    if (d / "ready").is_file() and not (d / "reply.txt").exists() and d.name not in self.seen:
                        q = json.loads((d / "question.json").read_text())
                        text = self.answer(d, q)
                        if text is None:
                            continue
                        self.seen.append(d.name)
                        (d / "reply.tmp").write_text(text)
                        os.replace(d / "reply.tmp", d / "reply.txt")
            except BaseException as exc:  # noqa: BLE001 - surfaced on exit
                self.errors.append(exc)
                return
            self._stop.wait(self.poll_s)


@contextlib.contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium browser (skips the test where Debian's chromium or Playwright is missing)."""
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"{CHROMIUM} is missing: `make setup` (scripts/system-deps.sh) installs Debian's chromium")
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is in the dev extra: pip install 'zsip[dev]'")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()


def open_page(browser: Any) -> tuple[Any, list[str]]:
    """A new page and the list its console errors and page errors go into."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page, errors


def non_blank(png: Path, min_std: float = 10.0) -> float:
    from PIL import Image

    arr = np.asarray(Image.open(png).convert("RGB"), dtype=np.float32)
    std = float(arr.std())
    assert std > min_std, f"{png} looks blank (pixel std {std:.1f})"
    return std


def wait_for(cond: Callable[[], Any], timeout_s: float = 20.0, what: str = "condition") -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")
