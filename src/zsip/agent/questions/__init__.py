"""Typed questions: the one contract between a method and whatever answers it (a model, a reader, the oracle).

See :mod:`zsip.agent.questions.base` for the contract; ZS-IP's questions are
in :mod:`~zsip.agent.questions.zsip`, the baselines' in :mod:`~zsip.agent.questions.marks`.
"""

from zsip.agent.questions.base import Asked, FreeField, Option, Picture, Question, ask, dash_lines, jsonable
from zsip.agent.questions.marks import (
    ContactPush,
    ExampleQuestion,
    MokaGraspQuestion,
    MokaLiftQuestion,
    MokaPushQuestion,
    PivotPickQuestion,
    PivotQuestion,
)
from zsip.agent.questions.zsip import (
    AnalyserQuestion,
    Decision,
    GraspAt,
    GraspQuestion,
    LiftQuestion,
    ObserveQuestion,
    PushQuestion,
)

__all__ = [
    "AnalyserQuestion", "Asked", "ContactPush", "Decision", "ExampleQuestion", "FreeField", "GraspAt", "GraspQuestion",
    "LiftQuestion", "MokaGraspQuestion", "MokaLiftQuestion", "MokaPushQuestion", "ObserveQuestion", "Option",
    "Picture", "PivotPickQuestion", "PivotQuestion", "PushQuestion", "Question", "ask", "dash_lines", "jsonable",
]
