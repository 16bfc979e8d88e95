"""The one interface of the LLM backends: count tokens, complete a prompt under a grammar by a deadline."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from lilo_common.errors import LiloError
from lilo_reasoner.prompt import Prompt


class BackendError(LiloError):
    """The backend failed while answering (crash, server error); the reasoner falls back."""


class DeadlineError(BackendError):
    """The answer was not complete by the deadline."""


@dataclass(frozen=True)
class Completion:
    text: str  # generated text after the prompt's JSON opening
    prompt_tokens: int
    completion_tokens: int
    first_token_s: float | None  # monotonic time the first generated token arrived (None: not streamed)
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
    def complete(self, prompt: Prompt, grammar: str, max_tokens: int, deadline: float) -> Completion:
        """Generate under ``grammar`` until it ends, ``max_tokens`` or the monotonic ``deadline``."""

    @abstractmethod
    def close(self) -> None:
        """Release the model or connection."""
