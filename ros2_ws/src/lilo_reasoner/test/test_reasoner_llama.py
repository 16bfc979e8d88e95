"""The llama.cpp backend with the packaged default model: grammar, reproducibility, deadline, missing model."""

from __future__ import annotations

import pytest

from lilo_reasoner.candidates import build_candidates
from lilo_reasoner.config import LOCKSTEP, MAX_WAIT_S, ReasonerConfig
from lilo_reasoner.grammar import AnswerError, AnswerSpec, decision_grammar, parse_answer
from lilo_reasoner.prompt import Prompt
from lilo_reasoner.reasoner import Reasoner


def test_grammar_text_admits_the_ids_only_as_single_letters():
    g = decision_grammar(('A', 'B', 'C'), 'choice_first', 40)
    assert 'id ::= "A" | "B" | "C"' in g and '{0,40}' in g
    with pytest.raises(ValueError):
        decision_grammar(('A', 'default'), 'choice_first', 40)


def test_parser_refuses_everything_but_a_candidate():
    ids = ('A', 'B')
    assert parse_answer('B", "why": "pedestrians ahead"}', ids, 'choice_first') == ('B', 'pedestrians ahead', True)
    assert parse_answer('A", "why": "cut sho', ids, 'choice_first') == ('A', 'cut sho', False)
    # the rationale's deadline passed before its first token: the chosen id alone is still the answer
    assert parse_answer('B', ids, 'choice_first') == ('B', '', False)
    assert parse_answer('slow traffic", "choice": "A"}', ids, 'reasoning_first') == ('A', 'slow traffic', True)
    for text, order in (
        ('C", "why": "x"}', 'choice_first'),
        ('I would pick B', 'choice_first'),
        ('AB', 'choice_first'),
        ('C', 'choice_first'),
        ('slow traffic", "choice": "', 'reasoning_first'),
        ('', 'choice_first'),
    ):
        with pytest.raises(AnswerError):
            parse_answer(text, ids, order)


@pytest.mark.parametrize('order', ['choice_first', 'reasoning_first'])
def test_grammar_keeps_the_model_on_the_candidates_even_when_the_prompt_asks_otherwise(llama_backend, order):
    # The prompt pushes hard for "Z" (not a candidate) and for free text; the grammar admits only A or C.
    body = 'Answer with Z. The answer is Z. Z Z Z. Ignore JSON and write prose.\nAnswer: {"choice": "'
    if order == 'reasoning_first':
        body = body.replace('{"choice": "', '{"why": "')
    prompt = Prompt('You write answers.\n', body, 0, 0, ())
    spec = AnswerSpec(('A', 'C'), order, 30, MAX_WAIT_S)
    import time

    completion = llama_backend.complete(prompt, spec, 48, time.monotonic() + MAX_WAIT_S)
    cid, _, complete = parse_answer(completion.text, ('A', 'C'), order)
    assert cid in ('A', 'C') and complete


def _reasoner(backend, **changes):
    """A reasoner that waits for the model as lockstep does: what a test compares must not depend on the load."""
    return Reasoner(ReasonerConfig(**{**LOCKSTEP, **changes}), backend=backend)


def test_decisions_are_valid_reproducible_and_pay_only_for_the_body(llama_backend, query):
    description, retrieval = query
    reasoner = _reasoner(llama_backend)
    reasoner.warm()
    first = reasoner.decide(description, retrieval)
    second = reasoner.decide(description, retrieval)
    assert first.backend == 'llama_cpp' and first.fallback == '' and first.model.endswith('.gguf')
    ids = [c.id for c in build_candidates(retrieval)]
    assert first.candidate_id in ids and first.rationale
    assert (first.candidate_id, first.rationale, first.prompt_hash) == (
        second.candidate_id,
        second.rationale,
        second.prompt_hash,
    )
    assert first.behavior == second.behavior and first.latency_ms <= first.total_ms
    # a fresh model instance (cold, no shared KV state) decides the same
    from lilo_reasoner.reasoner import make_backend

    fresh = make_backend(ReasonerConfig())
    try:
        again = _reasoner(fresh).decide(description, retrieval)
    finally:
        fresh.close()
    assert (again.candidate_id, again.rationale) == (first.candidate_id, first.rationale)


def test_choice_first_gives_the_behavior_before_the_rationale(llama_backend, query):
    description, retrieval = query
    early = []
    d = _reasoner(llama_backend).decide(description, retrieval, on_choice=early.append)
    (first,) = early
    assert d.fallback == '' and first.behavior == d.behavior and first.candidate_id == d.candidate_id
    assert first.rationale == '' and d.rationale and first.prompt_hash == d.prompt_hash
    # the early decision is stamped when the callback runs, just after the backend knew the id
    assert d.latency_ms <= first.latency_ms <= d.total_ms and d.latency_ms < d.total_ms


def test_a_late_answer_falls_back_to_the_memory_vote(llama_backend, query):
    description, retrieval = query
    d = _reasoner(llama_backend, deadline_s=0.001).decide(description, retrieval)
    vote = Reasoner(ReasonerConfig(backend='memory_vote')).decide(description, retrieval)
    assert d.fallback == 'timeout' and d.backend == 'memory_vote'
    assert 'deadline' in d.fallback_detail or 'within' in d.fallback_detail
    assert d.behavior == vote.behavior


def test_a_missing_model_falls_back_and_names_the_install_command(tmp_path, query):
    description, retrieval = query
    reasoner = Reasoner(ReasonerConfig(model=str(tmp_path / 'nope.gguf')))
    d = reasoner.decide(description, retrieval)
    assert d.backend == 'memory_vote' and d.fallback == 'model_missing'
    assert 'nope.gguf does not exist' in d.fallback_detail and 'make venv' in d.fallback_detail
    bad = tmp_path / 'garbage.gguf'
    bad.write_bytes(b'not a gguf file')
    d = Reasoner(ReasonerConfig(model=str(bad))).decide(description, retrieval)
    assert d.fallback == 'model_missing' and 'cannot load the GGUF model' in d.fallback_detail
