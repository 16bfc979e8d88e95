"""Any OpenAI-compatible completion endpoint (llama.cpp's server, Ollama, vLLM) over plain HTTP.

The prompt goes to ``/v1/completions`` as text with temperature 0, the seed and the GBNF grammar in the
``grammar`` field (llama.cpp's servers honour it; others may not, which is why the reasoner parses every
answer and falls back on garbage). The request's timeout is the decision's deadline.
"""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

from lilo_reasoner.backends.base import Backend, BackendError, Completion, DeadlineError, OnChoice
from lilo_reasoner.grammar import AnswerSpec
from lilo_reasoner.prompt import Prompt, estimate_tokens


class OpenAIBackend(Backend):
    name = 'openai'

    def __init__(self, url: str, model: str, *, seed: int, template: str):
        self.url = url.rstrip('/') + '/v1/completions'
        self.model = model or url
        self._model_field = model
        self.seed = seed
        self.template = 'plain' if template == 'auto' else template

    def count_tokens(self, text: str) -> int:
        return estimate_tokens(text)

    def prepare(self, prompt: Prompt) -> None:
        """Nothing to do here: the server keeps (or not) its own prefix cache."""

    def close(self) -> None:
        """Each request opens its own connection."""

    def complete(
        self, prompt: Prompt, spec: AnswerSpec, max_tokens: int, deadline: float, on_choice: OnChoice | None = None
    ) -> Completion:
        request = {
            'prompt': prompt.text,
            'max_tokens': max_tokens,
            'temperature': 0.0,
            'seed': self.seed,
            'grammar': spec.gbnf,
        }
        if self._model_field:
            request['model'] = self._model_field
        timeout = deadline - time.monotonic()
        if timeout <= 0:
            raise DeadlineError('no time left before the deadline')
        req = urllib.request.Request(
            self.url, json.dumps(request).encode(), {'Content-Type': 'application/json'}, method='POST'
        )
        try:
            with urllib.request.urlopen(req, timeout=timeout) as resp:
                body = json.loads(resp.read())
        except TimeoutError:
            raise DeadlineError(f'{self.url} did not answer within {timeout:.2f} s') from None
        except urllib.error.URLError as err:
            if isinstance(err.reason, TimeoutError):
                raise DeadlineError(f'{self.url} did not answer within {timeout:.2f} s') from None
            raise BackendError(f'{self.url}: {err.reason}') from None
        except (OSError, json.JSONDecodeError) as err:
            raise BackendError(f'{self.url}: {err}') from None
        try:
            text = body['choices'][0]['text']
            usage = body.get('usage') or {}
        except (KeyError, IndexError, TypeError):
            raise BackendError(f'{self.url}: not a completion response: {str(body)[:80]!r}') from None
        if not isinstance(text, str):
            raise BackendError(f'{self.url}: the completion text is not a string')
        return Completion(
            text,
            int(usage.get('prompt_tokens', prompt.tokens)),
            int(usage.get('completion_tokens', 0)),
            None,
        )
