"""Writing to disk: an output folder that can really be written, and JSON of numpy values and dataclasses.

At the simulator's level so that every layer that writes files (the scene
snapshot of ``zsip render`` in ``zsip.tasks.snapshot``, the episode records
and reports of ``zsip.eval``) shares one behaviour and one error message.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from zsip.errors import ZsipError


def prepare_dir(out: Path) -> Path:
    """Create ``out`` (and parents) and make sure it can be written, or say plainly why not."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ZsipError(f"--out {out} exists and is not a folder; give a folder to write into")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".zsip-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ZsipError(f"cannot write into {out}: {exc.strerror or exc}; choose a writable folder") from exc
    return out


def json_default(obj):
    """``json.dumps(..., default=json_default)``: numpy scalars and arrays, dataclasses, enums (their value)."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    if hasattr(obj, "value"):
        return obj.value
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
