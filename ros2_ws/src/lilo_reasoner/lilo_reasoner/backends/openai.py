"""Any OpenAI-compatible completion endpoint (llama.cpp's server, Ollama, vLLM) over plain HTTP.

The prompt goes to ``/v1/completions`` as text with temperature 0, the seed and the GBNF grammar in the
``grammar`` field (llama.cpp's servers honour it; others may not, which is why the reasoner parses every
answer and falls back on garbage). The decision's deadline bounds the whole request, not each read: a
server that trickles its answer a byte at a time has its connection shut down at the deadline (a per-read
timeout let it hold ``lilo reasoner decide`` and ``lilo eval`` forever). Only ``http://`` and ``https://``
URLs are taken.
"""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time
from urllib.parse import urlsplit

from lilo_common.errors import ConfigError
from lilo_reasoner.backends.base import Backend, BackendError, Completion, DeadlineError, OnChoice
from lilo_reasoner.grammar import AnswerSpec
from lilo_reasoner.prompt import Prompt, estimate_tokens


class OpenAIBackend(Backend):
    name = 'openai'

    def __init__(self, url: str, model: str, *, seed: int, template: str):
        self.url = url.rstrip('/') + '/v1/completions'
        parts = urlsplit(self.url)
        if parts.scheme not in ('http', 'https') or not parts.hostname:
            raise ConfigError(f'openai_url {url!r}: not an http:// or https:// server address')
        self._conn_class = http.client.HTTPSConnection if parts.scheme == 'https' else http.client.HTTPConnection
        self._netloc, self._path = parts.netloc, parts.path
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
        try:
            status, reason, data = self._post(json.dumps(request).encode(), deadline, timeout)
        except TimeoutError:
            raise DeadlineError(f'{self.url} did not answer within {timeout:.2f} s') from None
        except (OSError, http.client.HTTPException) as err:
            raise BackendError(f'{self.url}: {err}') from None
        if status != 200:
            raise BackendError(f'{self.url}: HTTP Error {status}: {reason}')
        try:
            body = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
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

    def _post(self, payload: bytes, deadline: float, timeout: float) -> tuple[int, str, bytes]:
        """(status, reason, body) of one POST, all of it by ``deadline``: a timer shuts the socket down then,
        which ends a read that is blocked or fed a byte at a time (TimeoutError)."""
        conn = self._conn_class(self._netloc, timeout=timeout)
        cut = threading.Event()

        def shut() -> None:
            cut.set()
            if conn.sock is not None:
                try:
                    conn.sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass  # closed meanwhile

        timer = threading.Timer(max(deadline - time.monotonic(), 0.0), shut)
        timer.daemon = True
        timer.start()
        try:
            conn.request('POST', self._path, payload, {'Content-Type': 'application/json'})
            resp = conn.getresponse()
            data = resp.read()
        except (OSError, http.client.HTTPException):
            if cut.is_set():
                raise TimeoutError from None
            raise
        finally:
            timer.cancel()
            conn.close()
        if cut.is_set():
            raise TimeoutError
        return resp.status, resp.reason, data
