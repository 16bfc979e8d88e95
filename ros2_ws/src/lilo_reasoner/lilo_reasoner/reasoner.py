"""One decision: candidates, prompt, the backend under a grammar and a deadline, and the fallback rules.

A model that is missing, crashes, is late (``deadline_s`` after the request; with ``choice_first`` the
candidate id must be in by then; its rationale may take ``rationale_s`` more and is cut there), or answers outside the grammar gives the
``memory_vote`` decision, with the reason in the record (:data:`FALLBACK_REASONS`). Model output is only
ever matched against the candidate ids, never executed or evaluated, and the chosen parameters pass
:class:`BehaviorParameters` validation again before they leave.

Inference runs on one worker thread (llama.cpp releases the GIL), so a caller such as the node keeps its
own thread; a request while the previous answer is still running gets the fallback (``busy``). The worker
thread runs at niceness ``cfg.nice`` (Linux: per thread), and llama.cpp's compute threads, which it starts
for every evaluation, inherit it: the 10 Hz planner in the same process keeps its priority.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout

from lilo_common.errors import LiloError
from lilo_memory.retrieval import Retrieval
from lilo_planner.behavior import BehaviorParameters, load_presets
from lilo_reasoner.backends.base import Backend, BackendError, Completion, DeadlineError
from lilo_reasoner.backends.memory_vote import evidence_is_clear, memory_vote
from lilo_reasoner.candidates import Candidate, build_candidates, by_id, preset_candidates
from lilo_reasoner.config import ReasonerConfig
from lilo_reasoner.decision import Decision
from lilo_reasoner.grammar import AnswerError, AnswerSpec, parse_answer
from lilo_reasoner.models import ModelMissingError, resolve_model
from lilo_reasoner.prompt import Prompt, build_prompt, estimate_tokens, prompt_prefix

#: Seconds the caller waits past the deadline for the backend to notice it (one token, one HTTP timeout).
_GRACE_S = 0.5


def _lower_priority(nice: int) -> None:
    """Raise this thread's niceness by ``nice`` (a no-op where threads have no niceness of their own)."""
    if nice and hasattr(os, 'setpriority'):
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(os.getpriority(os.PRIO_PROCESS, tid) + nice, 19))


def make_backend(cfg: ReasonerConfig) -> Backend | None:
    """The configured backend (None for memory_vote); ModelMissingError when its model is not installed."""
    if cfg.backend == 'memory_vote':
        return None
    if cfg.backend == 'openai':
        from lilo_reasoner.backends.openai import OpenAIBackend

        return OpenAIBackend(cfg.openai_url, cfg.openai_model, seed=cfg.seed, template=cfg.template)
    from lilo_reasoner.backends.llama_cpp import LlamaCppBackend

    return LlamaCppBackend(
        resolve_model(cfg.model),
        n_threads=cfg.n_threads,
        n_ctx=cfg.n_ctx,
        n_batch=cfg.n_batch,
        seed=cfg.seed,
        template=cfg.template,
    )


class Reasoner:
    """Decides with ``cfg.backend``; ``backend`` overrides it (tests, a shared model)."""

    def __init__(self, cfg: ReasonerConfig, backend: Backend | None = None, presets=None):
        self.cfg = cfg
        self.presets: dict[str, BehaviorParameters] = load_presets() if presets is None else presets
        self.missing = ''
        if backend is None and cfg.backend != 'memory_vote':
            try:
                backend = make_backend(cfg)
            except ModelMissingError as err:
                self.missing = str(err)
        self.backend = backend
        self._pool = (
            ThreadPoolExecutor(
                max_workers=1, thread_name_prefix='reasoner', initializer=_lower_priority, initargs=(cfg.nice,)
            )
            if backend
            else None
        )
        self._running: Future | None = None

    @property
    def model(self) -> str:
        return self.backend.model if self.backend else ''

    def _count(self, text: str) -> int:
        return self.backend.count_tokens(text) if self.backend else estimate_tokens(text)

    def warm(self) -> None:
        """Evaluate the static prompt prefix now, so the first decision pays only for its body."""
        if self.backend is not None:
            prefix = prompt_prefix(preset_candidates(self.presets), self.backend.template)
            self._pool.submit(self.backend.prepare, Prompt(prefix, '', 0, 0, ())).result()

    @property
    def _evidence(self) -> int:
        """How many best-estimated behaviors the candidates offer (0: the rule is not the evidence's)."""
        return self.cfg.evidence_candidates if self.cfg.vote == 'evidence' else 0

    def evidence_is_clear(self, retrieval: Retrieval) -> bool:
        """Whether the evidence rule decides without the model (``llm_role`` ambiguous): the rule's choice and
        the best other estimate are more than ``ambiguity_margin`` apart (or only one behavior has an estimate)."""
        if self.cfg.vote != 'evidence' or self.cfg.llm_role != 'ambiguous':
            return False
        return evidence_is_clear(retrieval, self.cfg.ambiguity_margin)

    def prompt(self, description: str, retrieval: Retrieval) -> tuple[tuple[Candidate, ...], Prompt]:
        candidates = build_candidates(retrieval, self.presets, self.cfg.examples, self._evidence)
        template = self.backend.template if self.backend else 'plain'
        prompt = build_prompt(
            description,
            retrieval,
            candidates,
            template=template,
            order=self.cfg.order,
            max_examples=self.cfg.examples,
            example_sentences=self.cfg.example_sentences,
            scene_sentences=self.cfg.scene_sentences,
            budget=self.cfg.prompt_tokens,
            count_tokens=self._count,
        )
        return candidates, prompt

    def idle(self, timeout: float | None = None) -> bool:
        """Wait until no answer is running (a timed-out one may still be); False if still running."""
        if self._running is None:
            return True
        try:
            self._running.exception(timeout=timeout)
        except FutureTimeout:
            return False
        return True

    def decide(
        self,
        description: str,
        retrieval: Retrieval,
        deadline_s: float | None = None,
        on_choice: Callable[[Decision], None] | None = None,
    ) -> Decision:
        """The decision for one scene; ``deadline_s`` overrides the configured deadline for this call.

        ``on_choice`` (``choice_first`` with a backend that knows the id early): called from the inference
        thread with the decision as soon as its behavior is known, before the rationale (then empty); the
        returned decision carries the same behavior with the rationale.
        """
        t0 = time.monotonic()
        candidates, prompt = self.prompt(description, retrieval)
        if self.backend is None:
            reason = ('model_missing', self.missing) if self.missing else ('', '')
            return self._vote(retrieval, prompt, t0, *reason)
        if self.evidence_is_clear(retrieval):
            return self._vote(retrieval, prompt, t0)
        if self._running is not None and not self._running.done():
            return self._vote(retrieval, prompt, t0, 'busy', 'the previous decision is still running')
        spec = AnswerSpec(
            tuple(c.id for c in candidates), self.cfg.order, self.cfg.rationale_chars, self.cfg.rationale_s
        )
        deadline_s = self.cfg.deadline_s if deadline_s is None else deadline_s
        deadline = t0 + deadline_s
        early = None
        if on_choice is not None:

            def early(cid: str) -> None:
                t = time.monotonic()
                on_choice(self._decision(candidates, prompt, cid, '', t0, t, t, 1, prompt.tokens))

        self._running = self._pool.submit(self.backend.complete, prompt, spec, self.cfg.max_tokens, deadline, early)
        try:
            wait = (
                max(deadline - time.monotonic(), 0)
                + _GRACE_S
                + (spec.rationale_s if spec.order == 'choice_first' else 0)
            )
            completion: Completion = self._running.result(timeout=wait)
        except FutureTimeout:
            return self._vote(retrieval, prompt, t0, 'timeout', f'no answer within {deadline_s} s')
        except DeadlineError as err:
            return self._vote(retrieval, prompt, t0, 'timeout', str(err))
        except BackendError as err:
            return self._vote(retrieval, prompt, t0, 'crash', str(err))
        except Exception as err:  # a backend bug must not stop the car: fall back and say what it was
            return self._vote(retrieval, prompt, t0, 'crash', f'{type(err).__name__}: {err}')
        t_end = time.monotonic()
        try:
            cid, rationale, complete = parse_answer(completion.text, spec.ids, self.cfg.order)
        except AnswerError as err:
            if completion.cut:
                late = f'stopped at the {deadline_s} s deadline before the choice was complete'
                return self._vote(retrieval, prompt, t0, 'timeout', late)
            return self._vote(retrieval, prompt, t0, 'invalid_answer', str(err))
        t_choice = completion.choice_s or t_end
        if t_choice > deadline:
            late = f'the answer came after {t_choice - t0:.2f} s, past the {deadline_s} s deadline'
            return self._vote(retrieval, prompt, t0, 'timeout', late)
        rationale += '' if complete else ' ...'
        try:
            return self._decision(
                candidates,
                prompt,
                cid,
                rationale,
                t0,
                t_choice,
                t_end,
                completion.completion_tokens,
                completion.prompt_tokens,
            )
        except LiloError as err:
            return self._vote(retrieval, prompt, t0, 'invalid_answer', str(err))

    def _decision(self, candidates, prompt, cid, rationale, t0, t_choice, t_end, completion_tokens, prompt_tokens):
        """The model's decision for candidate ``cid``; its parameters pass validation again (LiloError)."""
        chosen = by_id(candidates, cid)
        behavior = BehaviorParameters.from_dict(chosen.behavior.to_dict(), source=f'candidate {cid}')
        return Decision(
            cid,
            behavior,
            rationale,
            self.backend.name,
            self.backend.model,
            (t_choice - t0) * 1e3,
            (t_end - t0) * 1e3,
            prompt_tokens,
            completion_tokens,
            prompt.hash,
        )

    def _vote(self, retrieval, prompt, t0, fallback='', detail='') -> Decision:
        """The memory vote over every neighbour's winner (the model's candidates are a prefix of those)."""
        full = build_candidates(retrieval, self.presets, None, self._evidence)
        chosen, rationale = memory_vote(retrieval, full, self.cfg.vote)
        ms = (time.monotonic() - t0) * 1e3
        return Decision(
            chosen.id,
            chosen.behavior,
            rationale,
            'memory_vote',
            '',
            ms,
            ms,
            prompt.tokens,
            0,
            prompt.hash,
            fallback,
            detail,
        )

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        if self.backend is not None:
            self.backend.close()
