"""The privileged side's reasoner: the ``oracle`` VLM (beside the tasks; it reads the simulator, no method may).

Registered as the ``oracle`` provider through the package's entry points
(group ``zsip.vlm``), so the model clients in :mod:`zsip.vlm` never import it.
"""

from zsip.oracle.progress import pending_step, step_done
from zsip.oracle.reasoner import OracleVLM

__all__ = ["OracleVLM", "pending_step", "step_done"]
