"""llama-cpp-python in process: any GGUF by path, the static prefix's KV state kept between decisions.

The prefix and the body are tokenized separately and concatenated, so every decision's token list starts
with exactly the prefix's tokens, and llama.cpp's longest-prefix reuse (``Llama.generate``) evaluates only
the body. The prefix is always evaluated on its own first (here, or by :meth:`prepare`), and every decision
cuts the context back to it, so the batches a prompt is evaluated in, and with them the floating-point
results, never depend on what the cache held. Sampling is greedy (temperature 0) with a fixed seed: the same
prompt gives the same answer.

``choice_first``: the id is the best-scoring of the candidate ids' tokens right after the prompt (the
grammar's id rule as a mask over a handful of tokens; a grammar walk over the whole vocabulary costs
20-65 ms a token here), so the behavior is known once the body is evaluated; ``on_choice`` gets it then, and
the rationale follows under :attr:`AnswerSpec.rationale_gbnf`, for at most ``rationale_s`` after the id. Where an id is not a single token of the
model's vocabulary, and for ``reasoning_first``, the whole answer is generated under the grammar. The
deadline is a stopping criterion checked after every token.
"""

from __future__ import annotations

import os
import threading
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from lilo_reasoner.backends.base import Backend, BackendError, Completion, OnChoice
from lilo_reasoner.grammar import AnswerSpec
from lilo_reasoner.models import ModelMissingError
from lilo_reasoner.prompt import Prompt


def _llama_cpp():
    # llama.cpp's OpenMP threads spin at every barrier by default; on two shared cores a descheduled thread
    # makes the other spin for its whole time slice: 200 prompt tokens took 7 s instead of 1.5 s here.
    # libgomp reads this when the library loads, i.e. on the import below.
    os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
    try:
        import llama_cpp
    except ImportError as err:
        raise ModelMissingError(
            f'llama-cpp-python is not installed ({err}); install it with: make venv '
            '(builds llama-cpp-python==0.3.36 with the CPU-feature flags of the Makefile)'
        ) from None
    return llama_cpp


class LlamaCppBackend(Backend):
    name = 'llama_cpp'

    def __init__(self, model_path: Path, *, n_threads: int, n_ctx: int, n_batch: int, seed: int, template: str):
        llama_cpp = _llama_cpp()
        self._llama_cpp = llama_cpp
        self.model = Path(model_path).name
        try:
            self.llm = llama_cpp.Llama(
                model_path=str(model_path),
                n_ctx=n_ctx,
                n_threads=n_threads,
                n_threads_batch=n_threads,
                n_batch=n_batch,
                seed=seed,
                verbose=False,
            )
        except (ValueError, RuntimeError) as err:
            raise ModelMissingError(f'cannot load the GGUF model {model_path}: {err}') from None
        chat = str(self.llm.metadata.get('tokenizer.chat_template', ''))
        self.template = template if template != 'auto' else 'chatml' if '<|im_start|>' in chat else 'plain'
        self.seed = seed
        self._prefix: tuple[str, list[int]] | None = None
        self._evaluated = ''  # the prefix whose KV state the context holds
        self._lock = threading.Lock()  # one evaluation at a time; close() waits for a late one to stop

    def _tokens(self, text: str, bos: bool) -> list[int]:
        return self.llm.tokenize(text.encode(), add_bos=bos, special=True)

    def count_tokens(self, text: str) -> int:
        return len(self._tokens(text, False))

    def _prompt_tokens(self, prompt: Prompt) -> list[int]:
        if self._prefix is None or self._prefix[0] != prompt.prefix:
            self._prefix = (prompt.prefix, self._tokens(prompt.prefix, True))
        return self._prefix[1] + self._tokens(prompt.body, False)

    def prepare(self, prompt: Prompt) -> None:
        with self._lock:
            self._prepare(prompt)

    def _prepare(self, prompt: Prompt) -> None:
        tokens = self._prompt_tokens(prompt)[: len(self._prefix[1])]
        self.llm.reset()
        self.llm.eval(tokens)
        self._evaluated = prompt.prefix

    @lru_cache(maxsize=32)  # noqa: B019 - one backend per process; the grammar set per scene is small
    def _grammar(self, gbnf: str):
        return self._llama_cpp.LlamaGrammar.from_string(gbnf, verbose=False)

    @lru_cache(maxsize=8)  # noqa: B019 - the id sets are few (presets plus a few proven behaviors)
    def _id_tokens(self, ids: tuple[str, ...]) -> tuple[int, ...] | None:
        """Each id's single token, or None where some id is not one token of this model's vocabulary."""
        tokens = [self._tokens(i, False) for i in ids]
        return tuple(t[0] for t in tokens) if all(len(t) == 1 for t in tokens) else None

    def complete(
        self, prompt: Prompt, spec: AnswerSpec, max_tokens: int, deadline: float, on_choice: OnChoice | None = None
    ) -> Completion:
        with self._lock:
            try:
                return self._complete(prompt, spec, max_tokens, deadline, on_choice)
            except (RuntimeError, ValueError) as err:
                self._evaluated = ''  # the KV state is unknown now
                raise BackendError(f'llama.cpp failed: {err}') from None

    def _complete(self, prompt, spec, max_tokens, deadline, on_choice) -> Completion:
        if self._evaluated != prompt.prefix:
            self._prepare(prompt)
        tokens = self._prompt_tokens(prompt)
        # keep exactly the prefix's KV state: the body is evaluated in the same batches whatever the last
        # decision left in the context (Llama.generate reuses the longest common prefix of its input ids)
        self.llm.n_tokens = min(self.llm.n_tokens, len(self._prefix[1]))
        id_tokens = self._id_tokens(spec.ids) if spec.order == 'choice_first' else None
        if id_tokens is None:
            return self._generate(tokens, spec.gbnf, max_tokens, deadline, len(tokens), '', None)
        choice = self._choose(tokens, id_tokens)
        t_choice = time.monotonic()
        cid = spec.ids[id_tokens.index(choice)]
        if t_choice > deadline:
            return Completion(cid, len(tokens), 1, t_choice, cut=True)
        if on_choice is not None:
            on_choice(cid)
        return self._generate(
            tokens + [choice],
            spec.rationale_gbnf,
            max_tokens - 1,
            t_choice + spec.rationale_s,
            len(tokens),
            cid,
            t_choice,
        )

    def _choose(self, tokens: list[int], id_tokens: tuple[int, ...]) -> int:
        """The greedy id: evaluate the prompt, take the best-scoring of the ids' tokens."""
        allowed = np.asarray(id_tokens)

        def only_ids(_input_ids, scores):
            masked = np.full_like(scores, -np.inf)
            masked[allowed] = scores[allowed]
            return masked

        first = self.llm.generate(
            tokens, temp=0.0, logits_processor=self._llama_cpp.LogitsProcessorList([only_ids]), reset=True
        )
        try:
            return int(next(first))
        finally:
            first.close()

    def _generate(self, tokens, gbnf, max_tokens, deadline, prompt_tokens, head, t_choice) -> Completion:
        late = [False]

        def past_deadline(_ids, _logits) -> bool:
            late[0] = time.monotonic() > deadline
            return late[0]

        pieces: list[str] = [head]
        n = 1 if head else 0
        stream = self.llm.create_completion(
            prompt=tokens,
            max_tokens=max(max_tokens, 1),
            temperature=0.0,
            seed=self.seed,
            grammar=self._grammar(gbnf),
            stopping_criteria=self._llama_cpp.StoppingCriteriaList([past_deadline]),
            stream=True,
        )
        for chunk in stream:
            pieces.append(chunk['choices'][0]['text'])
            n += 1
        return Completion(''.join(pieces), prompt_tokens, n, t_choice, cut=late[0])

    def close(self) -> None:
        with self._lock:
            self.llm.close()
