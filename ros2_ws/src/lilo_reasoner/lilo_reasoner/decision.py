"""The decision record: what was chosen, why, by whom, how fast, from which prompt, and why a fallback."""

from __future__ import annotations

from dataclasses import dataclass

from lilo_planner.behavior import BehaviorParameters

#: Why a decision came from ``memory_vote`` instead of the configured model.
FALLBACK_REASONS = ('model_missing', 'timeout', 'crash', 'invalid_answer', 'busy')


@dataclass(frozen=True)
class Decision:
    candidate_id: str
    behavior: BehaviorParameters
    rationale: str
    backend: str  # the backend that produced it: llama_cpp, openai or memory_vote
    model: str  # the model file or server model ('' for memory_vote)
    latency_ms: float  # until the behavior was known (the id token with choice_first)
    total_ms: float  # until the whole answer (rationale included) was in
    prompt_tokens: int
    completion_tokens: int
    prompt_hash: str
    fallback: str = ''  # one of FALLBACK_REASONS when memory_vote stood in for the configured backend
    fallback_detail: str = ''

    def to_dict(self) -> dict:
        return {
            'candidate_id': self.candidate_id,
            'behavior': self.behavior.identity,
            'parameters': self.behavior.to_dict(),
            'rationale': self.rationale,
            'backend': self.backend,
            'model': self.model,
            'latency_ms': round(self.latency_ms, 2),
            'total_ms': round(self.total_ms, 2),
            'prompt_tokens': self.prompt_tokens,
            'completion_tokens': self.completion_tokens,
            'prompt_hash': self.prompt_hash,
            'fallback': self.fallback,
            'fallback_detail': self.fallback_detail,
        }
