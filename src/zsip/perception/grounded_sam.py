"""Text-prompted segmentation of real photos: GroundingDINO boxes, SAM masks (both through ``transformers``).

:class:`GroundedSAMSegmenter` implements :class:`zsip.perception.segment.Segmenter`:

1. GroundingDINO (``AutoProcessor`` + ``AutoModelForZeroShotObjectDetection``,
   default ``IDEA-Research/grounding-dino-tiny``) finds boxes for the
   descriptor, which it wants lower-case and ending with a period
   (:func:`detector_prompt`). A box is kept when its score is above
   ``box_threshold`` and at least one descriptor token is above
   ``text_threshold``; overlapping boxes are merged by non-maximum
   suppression and the best ``max_objects`` go on.
2. SAM (``SamModel`` + ``SamProcessor``, default ``facebook/sam-vit-base``;
   a SAM 2 checkpoint such as ``facebook/sam2.1-hiera-tiny`` is used through
   ``Sam2Model`` + ``Sam2Processor`` when this ``transformers`` has them)
   turns each box into one mask at the image's size.

Models load on the first :meth:`GroundedSAMSegmenter.segment` (or
:meth:`GroundedSAMSegmenter.load`) with ``from_pretrained(model_id,
local_files_only=True)`` (a local folder or the Hugging Face cache); only
when that fails and ``HF_HUB_OFFLINE`` is not set is the hub asked. Weights
that are not available raise :class:`ModelUnavailableError`, which says how
to get them (with ``HF_HUB_OFFLINE=1`` at once, without any hub look-up). ``torch`` and ``transformers`` are imported only then:
a missing one raises :class:`~zsip.errors.MissingDependencyError` naming the
``sam`` extra.
"""

from __future__ import annotations

import inspect
import os
import re
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zsip.errors import MissingDependencyError, ZsipError
from zsip.extras import require
from zsip.perception.segment import Segment, UnknownObjectError
from zsip.types import Frame

DEFAULT_DETECTOR_ID = "IDEA-Research/grounding-dino-tiny"
DEFAULT_SAM_ID = "facebook/sam-vit-base"

_TRUE = {"1", "ON", "YES", "TRUE"}
#: the tokens GroundingDINO's phrase decoding may leave in a label
_SPECIAL = re.compile(r"\[(CLS|SEP|PAD|UNK|MASK)\]|<s>|</s>|<pad>", re.IGNORECASE)


class ModelUnavailableError(ZsipError):
    """A model's weights cannot be loaded (not downloaded while offline, or a bad folder); the message says how to get them."""

    def __init__(self, role: str, model_id: str, arg: str, cause: BaseException | None = None):
        self.role, self.model_id, self.arg = role, model_id, arg
        if Path(model_id).expanduser().is_dir():
            how = (f"the folder {model_id!r} does not hold a loadable {role} checkpoint "
                   f"(save one there with `model.save_pretrained(...)` and `processor.save_pretrained(...)`)")
        else:
            offline = " (HF_HUB_OFFLINE is set, so the hub is not asked)" if hub_offline() else ""
            how = (f"its weights are not in the local Hugging Face cache{offline}; "
                   f"run `huggingface-cli download {model_id}` (or `hf download {model_id}`) on a machine with network, "
                   f"or pass a local folder holding the model and its processor as {arg}")
        why = f" [{type(cause).__name__}: {str(cause).strip().splitlines()[0] if str(cause).strip() else ''}]" if cause else ""
        super().__init__(f"cannot load the {role} {model_id!r}: {how}{why}")


def hub_offline() -> bool:
    """Whether ``HF_HUB_OFFLINE`` (or ``TRANSFORMERS_OFFLINE``) is set to a true value, read now."""
    return any((os.environ.get(k) or "").strip().upper() in _TRUE for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"))


def detector_prompt(descriptor: str) -> str:
    """The descriptor as GroundingDINO wants it: lower-case, single-spaced, ending with one period."""
    text = " ".join(descriptor.strip().lower().split()).rstrip(". ")
    return f"{text}." if text else ""


def _require(module: str):
    """:func:`zsip.extras.require`, naming the ``sam`` extra when the package is missing."""
    try:
        return require(module)
    except MissingDependencyError as exc:
        raise MissingDependencyError(
            f"{module!r} is not installed; GroundedSAMSegmenter needs it: install it with `pip install 'zsip[sam]'`"
        ) from exc


def _as_rgb(image: Frame | np.ndarray) -> np.ndarray:
    rgb = image.rgb if isinstance(image, Frame) or hasattr(image, "rgb") else image
    rgb = np.asarray(rgb)
    if rgb.ndim == 3 and rgb.shape[2] == 4:
        rgb = rgb[..., :3]
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise ZsipError(f"GroundedSAMSegmenter needs a Frame or an HxWx3 uint8 RGB array; got an array of shape "
                        f"{rgb.shape} and dtype {rgb.dtype}")
    return np.ascontiguousarray(rgb)


def _nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> list[int]:
    """Indices of the boxes kept by greedy non-maximum suppression, best score first."""
    order = list(np.argsort(-scores, kind="stable"))
    keep: list[int] = []
    areas = np.clip(boxes[:, 2] - boxes[:, 0], 0, None) * np.clip(boxes[:, 3] - boxes[:, 1], 0, None)
    while order:
        i = order.pop(0)
        keep.append(int(i))
        if not order or iou >= 1.0:
            continue
        rest = np.asarray(order)
        x0 = np.maximum(boxes[i, 0], boxes[rest, 0])
        y0 = np.maximum(boxes[i, 1], boxes[rest, 1])
        x1 = np.minimum(boxes[i, 2], boxes[rest, 2])
        y1 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
        union = areas[i] + areas[rest] - inter
        ious = np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
        order = [int(j) for j, v in zip(rest, ious) if v <= iou]
    return keep


@dataclass
class Detection:
    """One GroundingDINO box: pixels (x0, y0, x1, y1), score in [0, 1], and the words of the prompt it matched."""

    box: tuple[float, float, float, float]
    score: float
    phrase: str


class GroundedSAMSegmenter:
    """GroundingDINO + SAM: a text descriptor and a real photo -> masks, best first.

    Args:
        detector_id: hub id or local folder of a GroundingDINO checkpoint (model + processor).
        sam_id: hub id or local folder of a SAM (or SAM 2) checkpoint (model + processor).
        box_threshold: a box must score above this (the score is GroundingDINO's, in [0, 1]).
        text_threshold: at least one token of the descriptor must score above this for the box.
        device: torch device for both models ("cpu", "cuda", "cuda:1", ...).
        max_objects: at most this many segments are returned (after non-maximum suppression).
        nms_iou: boxes overlapping a better one by more than this IoU are dropped (1.0: keep all).
        label_source: ``"descriptor"`` (each Segment's label is the descriptor) or ``"detector"``
            (the prompt words GroundingDINO matched, the descriptor when it matched none).
        local_files_only: never ask the hub; ``None`` means "when HF_HUB_OFFLINE is set" (read at load time).
        min_mask_pixels: a SAM mask with fewer pixels is dropped (its object is not returned).

    :meth:`segment` raises :class:`UnknownObjectError` when no box passes the
    thresholds or every mask is empty, never returns an empty list.
    """

    def __init__(self, detector_id: str = DEFAULT_DETECTOR_ID, sam_id: str = DEFAULT_SAM_ID, *,
                 box_threshold: float = 0.30, text_threshold: float = 0.25, device: str = "cpu",
                 max_objects: int = 5, nms_iou: float = 0.5, label_source: str = "descriptor",
                 local_files_only: bool | None = None, min_mask_pixels: int = 1):
        if max_objects < 1:
            raise ZsipError(f"max_objects must be at least 1; got {max_objects}")
        if label_source not in ("descriptor", "detector"):
            raise ZsipError(f"label_source must be 'descriptor' or 'detector'; got {label_source!r}")
        self.detector_id, self.sam_id = str(detector_id), str(sam_id)
        self.box_threshold, self.text_threshold = float(box_threshold), float(text_threshold)
        self.device = device
        self.max_objects = int(max_objects)
        self.nms_iou = float(nms_iou)
        self.label_source = label_source
        self.local_files_only = local_files_only
        self.min_mask_pixels = int(min_mask_pixels)
        self._det_processor = self._det_model = None
        self._sam_processor = self._sam_model = None
        self._sam_kind = "sam"
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return (f"GroundedSAMSegmenter(detector_id={self.detector_id!r}, sam_id={self.sam_id!r}, "
                f"box_threshold={self.box_threshold}, text_threshold={self.text_threshold}, device={self.device!r})")

    # ------------------------------------------------------------------ loading
    @property
    def loaded(self) -> bool:
        return self._det_model is not None and self._sam_model is not None

    def load(self) -> GroundedSAMSegmenter:
        """Load both models now (otherwise the first :meth:`segment` does); raises :class:`ModelUnavailableError`."""
        with self._lock:
            if self._det_model is None:
                self._load_detector()
            if self._sam_model is None:
                self._load_sam()
        return self

    def _offline(self) -> bool:
        return hub_offline() if self.local_files_only is None else bool(self.local_files_only)

    def _from_pretrained(self, cls, model_id: str, role: str, arg: str, **kw):
        """``cls.from_pretrained``: from the folder or the local cache first; from the hub only when not offline."""
        try:
            return cls.from_pretrained(model_id, local_files_only=True, **kw)
        except (OSError, ValueError, KeyError) as exc:  # missing files, cache miss, bad folder
            if self._offline() or Path(model_id).expanduser().is_dir():
                raise ModelUnavailableError(role, model_id, arg, exc) from exc
        try:  # not cached and online: download (huggingface_hub retries a while when there is no network)
            return cls.from_pretrained(model_id, local_files_only=False, **kw)
        except (OSError, ValueError, KeyError) as exc:
            raise ModelUnavailableError(role, model_id, arg, exc) from exc

    def _load_detector(self) -> None:
        _require("torch")
        tf = _require("transformers")
        processor = self._from_pretrained(tf.AutoProcessor, self.detector_id, "GroundingDINO processor", "detector_id")
        model = self._from_pretrained(tf.AutoModelForZeroShotObjectDetection, self.detector_id,
                                      "GroundingDINO model", "detector_id")
        self._det_processor, self._det_model = processor, model.to(self.device).eval()

    def _load_sam(self) -> None:
        _require("torch")
        tf = _require("transformers")
        config = self._from_pretrained(tf.AutoConfig, self.sam_id, "SAM model", "sam_id")
        kind = getattr(config, "model_type", "sam")
        if kind.startswith("sam2"):
            if not (hasattr(tf, "Sam2Model") and hasattr(tf, "Sam2Processor")):
                raise ZsipError(f"{self.sam_id!r} is a SAM 2 checkpoint, which needs transformers with Sam2Model "
                                f"(>= 4.56; this is {tf.__version__}); or pass a SAM checkpoint such as {DEFAULT_SAM_ID!r}")
            model_cls, proc_cls, self._sam_kind = tf.Sam2Model, tf.Sam2Processor, "sam2"
        else:
            model_cls, proc_cls, self._sam_kind = tf.SamModel, tf.SamProcessor, "sam"
        try:
            processor = self._from_pretrained(proc_cls, self.sam_id, "SAM processor", "sam_id")
        except ImportError as exc:  # SAM 2's image processor needs torchvision
            raise MissingDependencyError(f"the {self._sam_kind} processor of {self.sam_id!r} needs a package that is "
                                         f"not installed ({exc}); install torchvision matching torch, or use a SAM "
                                         f"checkpoint such as {DEFAULT_SAM_ID!r}") from exc
        model = self._from_pretrained(model_cls, self.sam_id, "SAM model", "sam_id")
        self._sam_processor, self._sam_model = processor, model.to(self.device).eval()

    # ------------------------------------------------------------------ stages
    def detect(self, image: Frame | np.ndarray, descriptor: str) -> list[Detection]:
        """GroundingDINO boxes for ``descriptor`` that pass both thresholds, after NMS, best first (may be empty)."""
        return self._detect(_as_rgb(image), descriptor)[0]

    def _detect(self, rgb: np.ndarray, descriptor: str) -> tuple[list[Detection], float]:
        """The detections and the best raw box score (for the error message)."""
        torch = _require("torch")
        from PIL import Image
        self.load()
        prompt = detector_prompt(descriptor)
        h, w = rgb.shape[:2]
        proc = self._det_processor
        inputs = proc(images=Image.fromarray(rgb), text=prompt, return_tensors="pt").to(self.device)
        with torch.inference_mode():
            outputs = self._det_model(**inputs)
        logits = outputs.logits
        best_raw = float(torch.sigmoid(logits).max()) if logits.numel() else 0.0
        post = proc.post_process_grounded_object_detection
        params = inspect.signature(post).parameters
        kw: dict[str, Any] = {"text_threshold": self.text_threshold, "target_sizes": [(h, w)]}
        kw["threshold" if "threshold" in params else "box_threshold"] = self.box_threshold
        result = post(outputs, inputs["input_ids"], **kw)[0]
        labels = result.get("text_labels") if "text_labels" in result else result.get("labels")
        scores = result["scores"].detach().float().cpu().numpy()
        boxes = result["boxes"].detach().float().cpu().numpy().reshape(-1, 4)
        phrases = [self._clean_phrase(p) for p in (labels if labels is not None else [""] * len(scores))]
        ok = [i for i, p in enumerate(phrases) if p]  # some prompt token passed text_threshold
        if not ok:
            return [], best_raw
        boxes, scores = boxes[ok], scores[ok]
        phrases = [phrases[i] for i in ok]
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, w)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, h)
        keep = _nms(boxes, scores, self.nms_iou)
        return [Detection(tuple(float(v) for v in boxes[i]), float(np.clip(scores[i], 0.0, 1.0)), phrases[i])
                for i in keep], best_raw

    @staticmethod
    def _clean_phrase(phrase) -> str:
        text = _SPECIAL.sub(" ", str(phrase))
        return " ".join(text.replace(" .", ".").strip(" .").split())

    def masks_for_boxes(self, image: Frame | np.ndarray, boxes: Sequence[Sequence[float]]) -> list[np.ndarray]:
        """One HxW bool mask (at the image's size) per pixel box (x0, y0, x1, y1), by SAM, in the boxes' order."""
        torch = _require("torch")
        from PIL import Image
        rgb = _as_rgb(image)
        boxes = [[float(v) for v in b] for b in boxes]
        if not boxes:
            return []
        if any(len(b) != 4 for b in boxes):
            raise ZsipError(f"boxes must be (x0, y0, x1, y1) in pixels; got {boxes}")
        self.load()
        proc = self._sam_processor
        inputs = proc(images=Image.fromarray(rgb), input_boxes=[boxes], return_tensors="pt")
        pixel_values = inputs["pixel_values"].to(self.device)
        input_boxes = inputs["input_boxes"].to(self.device, dtype=pixel_values.dtype)
        with torch.inference_mode():
            out = self._sam_model(pixel_values=pixel_values, input_boxes=input_boxes, multimask_output=False)
        pred = out.pred_masks.detach().cpu()  # (1, n_boxes, 1, h', w')
        if "reshaped_input_sizes" in inputs:  # SAM: un-pad, then resize to the original image
            masks = proc.image_processor.post_process_masks(pred, inputs["original_sizes"], inputs["reshaped_input_sizes"])
        else:  # SAM 2
            masks = proc.post_process_masks(pred, inputs["original_sizes"])
        m = masks[0]
        m = m.numpy() if hasattr(m, "numpy") else np.asarray(m)
        m = m.reshape(len(boxes), -1, *m.shape[-2:])[:, 0].astype(bool)
        if m.shape[1:] != rgb.shape[:2]:  # never expected; keep the contract anyway
            raise ZsipError(f"SAM returned masks of size {m.shape[1:]} for an image of size {rgb.shape[:2]}")
        return [np.ascontiguousarray(x) for x in m]

    # ------------------------------------------------------------------ Segmenter
    def segment(self, frame: Frame | np.ndarray, descriptor: str) -> list[Segment]:
        """Masks of the objects matching ``descriptor``, best detector score first (never empty: raises instead)."""
        rgb = _as_rgb(frame)
        if not descriptor or not detector_prompt(descriptor):
            raise UnknownObjectError(descriptor, [], " (the descriptor is empty)")
        detections, best_raw = self._detect(rgb, descriptor)
        if not detections:
            raise UnknownObjectError(descriptor, [], f" (GroundingDINO found no box above box_threshold="
                                     f"{self.box_threshold:.2f} with a word above text_threshold="
                                     f"{self.text_threshold:.2f}; best box score {best_raw:.2f})")
        detections = detections[: self.max_objects]
        masks = self.masks_for_boxes(rgb, [d.box for d in detections])
        out = []
        for det, mask in zip(detections, masks):
            if int(mask.sum()) < self.min_mask_pixels:
                continue
            label = det.phrase if self.label_source == "detector" and det.phrase else descriptor
            out.append(Segment(mask, det.score, label, det.box))
        if not out:
            raise UnknownObjectError(descriptor, [], f" (GroundingDINO found {len(detections)} box(es) but SAM's "
                                     f"masks had fewer than {self.min_mask_pixels} pixel(s))")
        return out


__all__ = ["DEFAULT_DETECTOR_ID", "DEFAULT_SAM_ID", "Detection", "GroundedSAMSegmenter", "ModelUnavailableError",
           "detector_prompt", "hub_offline"]
