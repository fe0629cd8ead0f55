"""Episode folders: ``episode.json`` and every image, written as the episode goes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from PIL import Image

from zsip.perception.sidecar import write_labels_for
from zsip.sim.files import json_default, prepare_dir
from zsip.types import Episode, Frame


class EpisodeWriter:
    """Saves frames as PNGs in the episode folder and the episode as JSON (rewritten after every step)."""

    def __init__(self, out: Path):
        self.out = prepare_dir(out)
        (self.out / "images").mkdir(exist_ok=True)

    def save_rgb(self, name: str, rgb: np.ndarray) -> str:
        """Store an image as ``images/NAME.png``; returns that path relative to the episode folder."""
        rel = f"images/{name}.png"
        Image.fromarray(rgb).save(self.out / rel)
        write_labels_for(self.out / rel, rgb)  # an overlay's labels beside it, images/NAME.labels.json
        return rel

    def save_frame(self, name: str, frame: Frame) -> str:
        return self.save_rgb(name, frame.rgb)

    def write(self, episode: Episode) -> Path:
        path = self.out / "episode.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(dataclasses.asdict(episode), indent=2, default=json_default))
        tmp.replace(path)
        return path
