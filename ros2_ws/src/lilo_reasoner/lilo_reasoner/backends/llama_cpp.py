"""llama-cpp-python in process: any GGUF by path, the static prefix's KV state kept between decisions.

The prefix and the body are tokenized separately and concatenated, so every decision's token list starts
with exactly the prefix's tokens, and llama.cpp's longest-prefix reuse (``Llama.generate``) evaluates only
the body. The prefix is always evaluated on its own first (here, or by :meth:`prepare`), so the batches a
prompt is evaluated in, and with them the floating-point results, never depend on what the cache held. Sampling is greedy (temperature 0) with a fixed seed: the same prompt gives the same answer.
The deadline is a stopping criterion checked after every token.
"""

from __future__ import annotations

import time
from functools import lru_cache
from pathlib import Path

from lilo_reasoner.backends.base import Backend, BackendError, Completion
from lilo_reasoner.models import ModelMissingError
from lilo_reasoner.prompt import Prompt


def _llama_cpp():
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

    def _tokens(self, text: str, bos: bool) -> list[int]:
        return self.llm.tokenize(text.encode(), add_bos=bos, special=True)

    def count_tokens(self, text: str) -> int:
        return len(self._tokens(text, False))

    def _prompt_tokens(self, prompt: Prompt) -> list[int]:
        if self._prefix is None or self._prefix[0] != prompt.prefix:
            self._prefix = (prompt.prefix, self._tokens(prompt.prefix, True))
        return self._prefix[1] + self._tokens(prompt.body, False)

    def prepare(self, prompt: Prompt) -> None:
        tokens = self._prompt_tokens(prompt)[: len(self._prefix[1])]
        self.llm.reset()
        self.llm.eval(tokens)
        self._evaluated = prompt.prefix

    @lru_cache(maxsize=32)  # noqa: B019 - one backend per process; the grammar set per scene is small
    def _grammar(self, gbnf: str):
        return self._llama_cpp.LlamaGrammar.from_string(gbnf, verbose=False)

    def complete(self, prompt: Prompt, grammar: str, max_tokens: int, deadline: float) -> Completion:
        if self._evaluated != prompt.prefix:
            self.prepare(prompt)
        tokens = self._prompt_tokens(prompt)
        late = [False]

        def past_deadline(_ids, _logits) -> bool:
            late[0] = time.monotonic() > deadline
            return late[0]

        pieces: list[str] = []
        first = None
        n = 0
        try:
            stream = self.llm.create_completion(
                prompt=tokens,
                max_tokens=max_tokens,
                temperature=0.0,
                seed=self.seed,
                grammar=self._grammar(grammar),
                stopping_criteria=self._llama_cpp.StoppingCriteriaList([past_deadline]),
                stream=True,
            )
            for chunk in stream:
                if first is None:
                    first = time.monotonic()
                pieces.append(chunk['choices'][0]['text'])
                n += 1
        except (RuntimeError, ValueError) as err:
            self._evaluated = ''  # the KV state is unknown now
            raise BackendError(f'llama.cpp failed: {err}') from None
        return Completion(''.join(pieces), len(tokens), n, first, cut=late[0])

    def close(self) -> None:
        self.llm.close()
