"""The one interface of the LLM backends: count tokens, complete a prompt under a grammar by a deadline."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from lilo_common.errors import LiloError
from lilo_reasoner.grammar import AnswerSpec
from lilo_reasoner.prompt import Prompt

#: Called with the candidate id as soon as a ``choice_first`` answer's id is known (before the rationale).
OnChoice = Callable[[str], None]


class BackendError(LiloError):
    """The backend failed while answering (crash, server error); the reasoner falls back."""


class DeadlineError(BackendError):
    """The answer was not complete by the deadline."""


@dataclass(frozen=True)
class Completion:
    text: str  # generated text after the prompt's JSON opening
    prompt_tokens: int
    completion_tokens: int
    choice_s: float | None  # monotonic time the candidate id was known (None: only with the whole answer)
    cut: bool = False  # stopped at the deadline before the grammar's end


class Backend(ABC):
    """``name`` is the backend kind, ``model`` what answers (file name or server model)."""

    name: str = ''
    model: str = ''
    template: str = 'plain'

    @abstractmethod
    def count_tokens(self, text: str) -> int: ...

    @abstractmethod
    def prepare(self, prompt: Prompt) -> None:
        """Evaluate the static prefix ahead of the first decision (a no-op where nothing is cached)."""

    @abstractmethod
    def complete(
        self, prompt: Prompt, spec: AnswerSpec, max_tokens: int, deadline: float, on_choice: OnChoice | None = None
    ) -> Completion:
        """Answer under ``spec``'s grammar until it ends, ``max_tokens`` or the monotonic ``deadline``; call
        ``on_choice`` with the id as soon as it is known, where the backend knows it before the end."""

    @abstractmethod
    def close(self) -> None:
        """Release the model or connection."""
