"""The GBNF grammar that constrains the model's answer, and the parser that reads an answer back.

The prompt ends with the JSON object's opening (``{"choice": "`` or ``{"why": "``), so the first generated
token is already content: with ``choice_first`` it is the candidate id, a single capital letter, and the
behavior is known after one token. The rationale admits printable ASCII without quotes or backslashes, so
under the grammar the answer always parses; :func:`parse_answer` still checks everything, because the
``openai`` backend's server may ignore the grammar.

:class:`AnswerSpec` is what a backend gets: the ids, the order and the rationale length, with the whole
answer's grammar (:attr:`AnswerSpec.gbnf`) and, for ``choice_first``, the grammar of what follows the id
(:attr:`AnswerSpec.rationale_gbnf`). A backend that can read the model's next-token scores picks the id as
the best-scoring candidate id token (the id rule of the grammar, applied as a mask over the ids' tokens
instead of a grammar walk over the whole vocabulary) and generates the rest under ``rationale_gbnf``: the
answer is the grammar's language either way.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

from lilo_common.errors import LiloError

#: printable ASCII without '"' and '\\'
_TEXT_CHAR = r'[ !#-\[\]-~]'


class AnswerError(LiloError):
    """The model's answer is not the JSON object the grammar describes, or names no candidate."""


def answer_opening(order: str) -> str:
    """What the prompt ends with: the start of the JSON answer, up to the first generated field."""
    return '{"choice": "' if order == 'choice_first' else '{"why": "'


def decision_grammar(ids: tuple[str, ...], order: str, rationale_chars: int) -> str:
    """GBNF for the rest of the answer after :func:`answer_opening`; admits exactly ``ids`` as the choice."""
    if not ids or any(not re.fullmatch(r'[A-Z]', i) for i in ids):
        raise ValueError(f'candidate ids must be single capital letters, got {ids!r}')
    choice = ' | '.join(f'"{i}"' for i in ids)
    why = f'{_TEXT_CHAR}{{0,{int(rationale_chars)}}}'
    if order == 'choice_first':
        root = 'root ::= id "\\", \\"why\\": \\"" why "\\"}"'
    else:
        root = 'root ::= why "\\", \\"choice\\": \\"" id "\\"}"'
    return f'{root}\nid ::= {choice}\nwhy ::= {why}\n'


def rationale_grammar(rationale_chars: int) -> str:
    """GBNF for what follows the id of a ``choice_first`` answer: ``", "why": "<rationale>"}``."""
    return f'root ::= "\\", \\"why\\": \\"" why "\\"}}"\nwhy ::= {_TEXT_CHAR}{{0,{int(rationale_chars)}}}\n'


@dataclass(frozen=True)
class AnswerSpec:
    """The answer a decision asks for: one of ``ids``, in ``order``, a rationale of at most ``rationale_chars``;
    with ``choice_first``, where the id is known before the rationale, the rationale may take ``rationale_s``
    seconds after the id (the behavior already drives meanwhile)."""

    ids: tuple[str, ...]
    order: str
    rationale_chars: int
    rationale_s: float

    def __post_init__(self) -> None:
        decision_grammar(self.ids, self.order, self.rationale_chars)  # validates the ids

    @property
    def gbnf(self) -> str:
        return decision_grammar(self.ids, self.order, self.rationale_chars)

    @property
    def rationale_gbnf(self) -> str:
        return rationale_grammar(self.rationale_chars)


def parse_answer(text: str, ids: tuple[str, ...], order: str) -> tuple[str, str, bool]:
    """``(id, rationale, complete)`` from the generated text (without the opening).

    A ``choice_first`` answer cut short after its id (token limit or deadline) still counts: the id was
    generated, only the rationale is partial (``complete`` False), or missing where the rationale's deadline
    passed before its first token (a loaded machine). Anything else that is not the grammar's
    object naming one of ``ids`` raises :class:`AnswerError`.
    """
    full = answer_opening(order) + text
    try:
        obj = json.loads(full)
    except json.JSONDecodeError:
        obj = None
    if isinstance(obj, dict) and set(obj) == {'choice', 'why'} and all(isinstance(v, str) for v in obj.values()):
        if obj['choice'] not in ids:
            raise AnswerError(f'the answer names {obj["choice"]!r}, not one of the candidates {", ".join(ids)}')
        return obj['choice'], obj['why'].strip(), True
    if order == 'choice_first':
        m = re.match(r'([A-Z])(?:$|"(?:, "why": "([^"\\]*))?)', text)
        if m and m.group(1) in ids:
            return m.group(1), (m.group(2) or '').strip(), False
    raise AnswerError(f'the answer is not the expected JSON object: {text[:80]!r}')
