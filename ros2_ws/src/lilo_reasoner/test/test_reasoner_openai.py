"""The openai backend against llama-cpp-python's own server on 127.0.0.1, and every way a server can fail."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from lilo_common.errors import ConfigError
from lilo_reasoner.config import LOCKSTEP, MAX_WAIT_S, ReasonerConfig
from lilo_reasoner.models import resolve_model
from lilo_reasoner.reasoner import Reasoner


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def llama_server(tmp_path_factory):
    port = _free_port()
    log = tmp_path_factory.mktemp('llama_server') / 'server.log'
    cmd = [sys.executable, '-m', 'llama_cpp.server', '--model', str(resolve_model(ReasonerConfig().model))]
    cmd += ['--host', '127.0.0.1', '--port', str(port), '--n_ctx', '2048', '--n_threads', '1', '--seed', '0']
    env = {**os.environ, 'OMP_WAIT_POLICY': 'PASSIVE'}  # as the in-process backend (backends/llama_cpp.py)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log.open('w'), env=env)  # a file: long log
    url = f'http://127.0.0.1:{port}'
    try:
        give_up = time.monotonic() + MAX_WAIT_S  # generous: the server loads the model on a busy machine too
        while time.monotonic() < give_up:
            if proc.poll() is not None:
                raise RuntimeError(f'llama_cpp.server exited: {log.read_text()[-2000:]}')
            try:
                urllib.request.urlopen(url + '/v1/models', timeout=1).close()
                break
            except OSError:
                time.sleep(0.25)
        else:
            raise RuntimeError(f'llama_cpp.server did not come up in {MAX_WAIT_S:g} s: {log.read_text()[-2000:]}')
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _openai(url, **changes):
    return Reasoner(ReasonerConfig(**{'backend': 'openai', 'openai_url': url, **LOCKSTEP, **changes}))


def test_openai_backend_decides_through_llama_cpp_server(llama_server, query):
    description, retrieval = query
    reasoner = _openai(llama_server)
    d = reasoner.decide(description, retrieval)
    assert d.backend == 'openai' and d.fallback == '', d.fallback_detail
    assert d.candidate_id in [c.id for c in reasoner.prompt(description, retrieval)[0]]
    assert d.prompt_tokens > 100 and d.completion_tokens > 0
    again = reasoner.decide(description, retrieval)
    assert (again.candidate_id, again.rationale) == (d.candidate_id, d.rationale)


class _Canned(BaseHTTPRequestHandler):
    status = 200
    body = b''
    delay = 0.0

    def do_POST(self):
        self.rfile.read(int(self.headers['Content-Length']))
        time.sleep(self.delay)
        self.send_response(self.status)
        self.send_header('Content-Type', 'application/json')
        self.end_headers()
        self.wfile.write(self.body)

    def log_message(self, *args):
        pass


@pytest.fixture
def canned():
    """A local endpoint that answers every completion request with a fixed (bad) response."""
    servers = []

    def start(status=200, body=b'', delay=0.0):
        handler = type('Handler', (_Canned,), {'status': status, 'body': body, 'delay': delay})
        server = ThreadingHTTPServer(('127.0.0.1', 0), handler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f'http://127.0.0.1:{server.server_address[1]}'

    yield start
    for s in servers:
        s.shutdown()
        s.server_close()


def _completion(text):
    return json.dumps({'choices': [{'text': text}], 'usage': {'prompt_tokens': 5, 'completion_tokens': 3}}).encode()


@pytest.mark.parametrize(
    'response, reason, detail',
    [
        ((200, _completion('I would pick B, it is safer.')), 'invalid_answer', 'not the expected JSON'),
        ((200, _completion('Q", "why": "invented"}')), 'invalid_answer', 'not one of the candidates'),
        ((200, b'<html>gateway</html>'), 'crash', 'Expecting value'),
        ((500, b'{"error": "boom"}'), 'crash', 'Internal Server Error'),
        ((200, b'{"choices": []}'), 'crash', 'not a completion response'),
    ],
)
def test_garbage_and_server_errors_fall_back_with_their_reason(canned, query, response, reason, detail):
    description, retrieval = query
    vote = Reasoner(ReasonerConfig(backend='memory_vote')).decide(description, retrieval)
    d = _openai(canned(*response)).decide(description, retrieval)
    assert (d.backend, d.fallback) == ('memory_vote', reason) and detail in d.fallback_detail
    assert d.behavior == vote.behavior


def test_a_dead_or_slow_server_falls_back(canned, query):
    description, retrieval = query
    d = _openai(f'http://127.0.0.1:{_free_port()}').decide(description, retrieval)
    assert d.fallback == 'crash' and 'refused' in d.fallback_detail.lower()
    slow = canned(200, _completion('A", "why": "late"}'), delay=30.0)
    d = _openai(slow, deadline_s=0.2).decide(description, retrieval)
    assert d.fallback == 'timeout' and d.total_ms < 30_000  # at the deadline, not when the server answers


class _Trickle(BaseHTTPRequestHandler):
    """Answers 200 and then one byte of its body every 50 ms, for up to ``for_s`` (headers too, if asked)."""

    for_s = 120.0
    headers_too = False

    def _drip(self, data: bytes, until: float) -> bool:
        for i in range(len(data)):
            if time.monotonic() > until:
                return False
            self.wfile.write(data[i : i + 1])
            self.wfile.flush()
            time.sleep(0.05)
        return True

    def do_POST(self):
        self.rfile.read(int(self.headers['Content-Length']))
        until = time.monotonic() + self.for_s
        body = b' ' * 100_000 + _completion('A", "why": "slowly"}')
        head = f'HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n'.encode()
        try:
            if self.headers_too:
                self._drip(head, until)
            else:
                self.wfile.write(head)
            self._drip(body, until)
        except OSError:
            pass  # the client hung up: what it should do at its deadline

    def log_message(self, *args):
        pass


@pytest.mark.parametrize('headers_too', [False, True], ids=['body', 'headers'])
def test_a_server_that_trickles_its_answer_is_cut_at_the_deadline_and_close_returns(query, headers_too):
    description, retrieval = query
    handler = type('Handler', (_Trickle,), {'headers_too': headers_too})
    server = ThreadingHTTPServer(('127.0.0.1', 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        reasoner = _openai(f'http://127.0.0.1:{server.server_address[1]}', deadline_s=0.5, rationale_s=0.0)
        first = reasoner.decide(description, retrieval)
        assert first.fallback == 'timeout' and first.backend == 'memory_vote'
        # the request ends at its deadline, so the next decision is not refused as busy and close returns
        assert reasoner.idle(timeout=60), 'the trickled request still runs'
        assert reasoner.decide(description, retrieval).fallback == 'timeout'
        closing = threading.Thread(target=reasoner.close, daemon=True)
        closing.start()
        closing.join(timeout=60)  # generous; the server would trickle for 120 s
        assert not closing.is_alive(), 'Reasoner.close waits for the trickled request'
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize('url', ['file:///etc/passwd', 'ftp://127.0.0.1/', '127.0.0.1:8080', 'http://'])
def test_only_http_server_urls_are_taken(url):
    with pytest.raises(ConfigError, match='openai_url'):
        Reasoner(ReasonerConfig(backend='openai', openai_url=url))
