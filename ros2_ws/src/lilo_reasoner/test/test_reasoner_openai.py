"""The openai backend against llama-cpp-python's own server on 127.0.0.1, and every way a server can fail."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from lilo_reasoner.config import ReasonerConfig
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
    cmd = [sys.executable, '-m', 'llama_cpp.server', '--model', str(resolve_model('smollm2'))]
    cmd += ['--host', '127.0.0.1', '--port', str(port), '--n_ctx', '2048', '--n_threads', '1', '--seed', '0']
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log.open('w'))  # a file: the log is long
    url = f'http://127.0.0.1:{port}'
    try:
        for _ in range(480):
            if proc.poll() is not None:
                raise RuntimeError(f'llama_cpp.server exited: {log.read_text()[-2000:]}')
            try:
                urllib.request.urlopen(url + '/v1/models', timeout=1).close()
                break
            except OSError:
                time.sleep(0.25)
        else:
            raise RuntimeError(f'llama_cpp.server did not come up in 120 s: {log.read_text()[-2000:]}')
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _openai(url, **changes):
    return Reasoner(ReasonerConfig(**{'backend': 'openai', 'openai_url': url, 'deadline_s': 60.0, **changes}))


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
    slow = canned(200, _completion('A", "why": "late"}'), delay=1.0)
    d = _openai(slow, deadline_s=0.2).decide(description, retrieval)
    assert d.fallback == 'timeout' and d.total_ms < 900
