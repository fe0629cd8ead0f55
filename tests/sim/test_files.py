"""Output folders and JSON of numpy values: shared by the scene snapshot and the episode records."""

import json
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pytest

from zsip.errors import ZsipError
from zsip.sim.files import json_default, prepare_dir


def test_prepare_dir_makes_the_folder_and_refuses_a_file(tmp_path):
    out = prepare_dir(tmp_path / "a" / "b")
    assert out.is_dir() and not any(out.iterdir())
    (tmp_path / "file").write_text("x")
    with pytest.raises(ZsipError, match="is not a folder"):
        prepare_dir(tmp_path / "file")


def test_json_default_writes_numpy_dataclasses_and_enums():
    class Kind(Enum):
        PUSH = "push"

    @dataclass
    class Point:
        x: float

    text = json.dumps({"a": np.float32(1.5), "b": np.arange(3), "c": Point(2.0), "d": Kind.PUSH}, default=json_default)
    assert json.loads(text) == {"a": 1.5, "b": [0, 1, 2], "c": {"x": 2.0}, "d": "push"}
    with pytest.raises(TypeError, match="not JSON serialisable"):
        json.dumps({"x": object()}, default=json_default)
