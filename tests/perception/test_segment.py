"""The simulator segmenter: paraphrases of every task object, visible parts only, typed errors."""

import numpy as np
import pytest

from zsip.perception.segment import Segmenter, SimSegmenter, UnknownObjectError
from zsip.tasks import build_scene

PARAPHRASES = {
    "task1": {"eraser": ["the black eraser", "whiteboard cleaner", "the dark rectangular eraser"]},
    "task2": {"tin": ["aluminium tin", "the silver can", "round aluminum container"]},
    "task3": {"lego_blocks": ["the lego blocks", "colourful toy bricks", "stack of legos"],
              "brick_blue": ["blue lego brick"], "brick_yellow": ["yellow lego brick"]},
    "task4": {"blue_block": ["the blue block", "blue wooden cube"], "paper": ["sheet of paper"]},
    "task5": {"red_block": ["red cube"], "green_structure": ["green block structure", "green lego"],
              "cardboard_box": ["cardboard box", "the open carton"]},
    "task6": {"eraser": ["whiteboard eraser"]},
    "task7": {"eraser": ["eraser between the blocks"], "red_block": ["the red object"],
              "yellow_block": ["yellow block"]},
    "task8": {"book": ["brown book on the cup", "the hardback"], "cup": ["white cup", "the mug"]},
}


@pytest.mark.parametrize("tid", sorted(PARAPHRASES))
def test_paraphrases_of_every_task_object_resolve(tid):
    scene = build_scene(tid, 0)
    frame = scene.world.render("cam1", depth=False)
    seg = SimSegmenter.for_world(scene.world)
    assert isinstance(seg, Segmenter)
    for name, phrases in PARAPHRASES[tid].items():
        for phrase in phrases:
            best = seg.segment(frame, phrase)[0]
            assert best.label == name, f"{phrase!r} -> {best.label}"
            assert best.mask.dtype == bool and best.area > 0 and 0 <= best.score <= 1


def test_only_the_visible_part_is_returned():
    scene = build_scene("task4", 0)
    frame = scene.world.render("cam1", depth=False)
    seg = SimSegmenter.for_world(scene.world)
    paper = seg.segment(frame, "sheet of paper")[0]
    block = frame.mask("blue_block")
    assert not (paper.mask & block).any()  # the block hides part of the sheet; that part is not returned


def test_unknown_or_hidden_descriptor_lists_the_visible_objects():
    scene = build_scene("task1", 0, clutter=0)  # the bare scene: the eraser and the box it hides
    frame = scene.world.render("cam1", depth=False)
    seg = SimSegmenter.for_world(scene.world)
    with pytest.raises(UnknownObjectError, match="visible objects: eraser") as err:
        seg.segment(frame, "a rubber duck")
    assert err.value.visible == ["eraser"]
    with pytest.raises(UnknownObjectError):  # the clip box is there, but hidden under the eraser
        seg.segment(frame, "box of paper clips")
    with pytest.raises(UnknownObjectError, match="empty"):
        seg.segment(frame, "  ")


def test_colour_words_pick_between_look_alikes():
    scene = build_scene("task7", 0)
    frame = scene.world.render("cam1", depth=False)
    seg = SimSegmenter.for_world(scene.world)
    assert seg.segment(frame, "the red block")[0].label == "red_block"
    assert seg.segment(frame, "the yellow block")[0].label == "yellow_block"
    assert np.any(seg.segment(frame, "the red block")[0].mask)
