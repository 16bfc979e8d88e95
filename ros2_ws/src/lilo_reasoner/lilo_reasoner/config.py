"""The reasoner's settings: which backend and model decide, how long they may take, how big the prompt is.

One frozen :class:`ReasonerConfig` (the project's :class:`lilo_common.config.Config` loader), shared by the
CLI, the benchmark and the node. Defaults: the measured default model on one thread (docs/reasoner.md), temperature 0 and a fixed
seed (same input, same prompt, same decision).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lilo_common.config import Config, setting
from lilo_common.errors import ConfigError

BACKENDS = ('llama_cpp', 'openai', 'memory_vote')
#: "choice_first": the candidate id is generated first (applied at once), the rationale follows;
#: "reasoning_first": chain of thought first, then the id.
ORDERS = ('choice_first', 'reasoning_first')
TEMPLATES = ('auto', 'plain', 'chatml')
#: memory_vote rules; ``evidence`` is the memory's outcome-vector estimate, ``cluster_first`` the paper's P_k*.
VOTES = ('cluster_first', 'neighbours', 'evidence')
#: ``ambiguous``: under the evidence rule the model decides only where the two best estimates are within
#: ``ambiguity_margin``; elsewhere the evidence rule decides (the reasoning role the paper gives the model).
LLM_ROLES = ('always', 'ambiguous')
#: The longest wait a config admits, for the answer and for its rationale. Ten minutes: the inference thread
#: runs niced, and beside two busy loops on two cores (load 18 from other work) one decision of the default
#: model took 40-120 s here, so a bound of one minute made lockstep decisions fall back under load.
MAX_WAIT_S = 600.0
#: Lockstep reasoning (evaluation, and every test that compares decisions): the simulation waits for the model
#: up to MAX_WAIT_S, so that a decision does not depend on the machine's load; only a hung model still falls
#: back. Not niced: nothing of the drive runs while the simulation waits, and beside other work a niced thread
#: got a small part of a core (a reasoner test took 24 min for 48 s of CPU beside two busy loops).
LOCKSTEP = {'deadline_s': MAX_WAIT_S, 'rationale_s': MAX_WAIT_S, 'nice': 0}


@dataclass(frozen=True)
class ReasonerConfig(Config):
    SOURCE: ClassVar[str] = 'reasoner config'

    backend: str = setting('llama_cpp', choices=BACKENDS, doc='who decides')
    model: str = setting('gemma3-270m', doc='a packaged model name (gemma3-270m, smollm2) or a GGUF path')
    n_threads: int = setting(1, low=1, high=64, doc="llama.cpp threads (1: the other core stays the planner's)")
    nice: int = setting(10, low=0, high=19, doc='niceness of the inference thread (and the threads it starts)')
    n_ctx: int = setting(2048, low=256, high=32768, doc='context window in tokens')
    n_batch: int = setting(512, low=8, high=4096, doc='prompt evaluation batch in tokens')
    seed: int = setting(0, low=0, high=2**31 - 1, doc='sampling seed (temperature is always 0)')
    template: str = setting('auto', choices=TEMPLATES, doc='prompt wrapping; auto: from the GGUF chat template')
    order: str = setting('choice_first', choices=ORDERS, doc='choice before or after the rationale')
    rationale_chars: int = setting(80, low=8, high=1000, doc='longest rationale the grammar admits')
    max_tokens: int = setting(24, low=4, high=1024, doc='generated tokens at most')
    prompt_tokens: int = setting(1024, low=128, high=32768, doc='prompt budget (truncated in documented order)')
    examples: int = setting(3, low=0, high=32, doc='few-shot examples from memory at most')
    example_sentences: int = setting(0, low=-1, high=20, doc='sentences of each example description; -1: all')
    scene_sentences: int = setting(0, low=0, high=20, doc='sentences of the terse scene description; 0: all')
    deadline_s: float = setting(1.0, low=0.0, high=MAX_WAIT_S, low_open=True, doc='later answers fall back')
    rationale_s: float = setting(
        2.0,
        low=0.0,
        high=MAX_WAIT_S,
        doc='choice_first: seconds the rationale may take after the choice (it drives already)',
    )
    openai_url: str = setting('http://127.0.0.1:8080', doc='OpenAI-compatible server (backend openai)')
    openai_model: str = setting('', doc='model name sent to the server (empty: the server default)')
    vote: str = setting(
        'evidence',
        choices=VOTES,
        doc="memory_vote rule: the evidence's best estimate, the cluster's proven behavior, or the neighbours' vote",
    )
    evidence_candidates: int = setting(
        3, low=1, high=20, doc='vote evidence: best-estimated behaviors offered besides the presets'
    )
    llm_role: str = setting(
        'ambiguous',
        choices=LLM_ROLES,
        doc='vote evidence: the model decides only where the evidence is close (default), or always',
    )
    # chosen by `lilo reasoner crossval` on learning records (docs/reasoner.md): the widest margin at which the
    # default model costs no regret against the evidence rule
    ambiguity_margin: float = setting(
        0.1, low=0.0, high=100.0, doc="llm_role ambiguous: the rule's choice and the best other estimate this close"
    )

    def validate(self) -> None:
        if self.prompt_tokens + self.max_tokens > self.n_ctx:
            raise ConfigError(
                f'{self.SOURCE}: prompt_tokens {self.prompt_tokens} + max_tokens {self.max_tokens} '
                f'exceed n_ctx {self.n_ctx}'
            )
