"""The reasoner's prompt: a static prefix evaluated once, and a compact per-decision body.

Prefix (the same for every decision, so llama.cpp keeps its KV state): the closed-loop driving task, the
inputs and how to read them, the output, the presets with their parameters in plain words, and two worked
examples of the answer (made up, not drawn from any split). Body: the scene's motion description in its
terse form (:func:`lilo_perception.motion_description.terse_description`), the few-shot examples retrieved
from memory on one line (nearest first: scenario type, named once for a run of one type, the candidate that
won there, its gain over the default), the proven behaviors, the parameters of non-preset candidates (without
units) and the opening of the JSON answer. Under the evidence rule (candidates with estimates) the examples
name their types only, and an ``Evidence:`` line (each candidate's estimated gain over the default and its
support, best first) replaces the winners and the parameters.

Compact on purpose: every body token costs prompt-evaluation time on two cores (a 135M-270M model
evaluates 90-280 tokens a second here), and the decision waits for all of them. ``scene_sentences`` keeps the
scene's first sentences (0: all), ``example_sentences`` adds each example's own terse description
(0: none, -1: all). Token budget: when prefix + body exceed ``prompt_tokens``, the body is shortened in this
order until it fits: (1) drop the farthest examples, down to one; (2) drop the examples' descriptions (type,
winner and gain stay); (3) cut the scene description to its first sentences, down to one; (4) drop the last
example. If it still does not fit, :class:`PromptError`. Same input, same prompt (and the same
``prompt_hash``).

Log text never reaches the prompt as it is: a neighbour's scenario type comes from its log's
``scenario_tag.type``, so only the 14 known types (:data:`lilo_common.scenario.SCENARIO_TYPES`) are shown by
name and any other text as :data:`OTHER_TYPE` (a crafted type with newlines and a forged ``Proven:`` line
made the model choose another behavior). Everything else in the body is the project's own text or numbers.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

from lilo_common.errors import ConfigError
from lilo_common.scenario import SCENARIO_TYPES
from lilo_memory.retrieval import Neighbour, Retrieval
from lilo_perception.motion_description import terse_description
from lilo_planner.behavior import BehaviorParameters
from lilo_reasoner.candidates import Candidate, neighbour_winner
from lilo_reasoner.grammar import answer_opening

_DEFAULT = BehaviorParameters()
#: How a scenario type outside the 14 known ones appears in a prompt.
OTHER_TYPE = 'other_type'

SYSTEM = (
    'You choose the driving behavior of a self-driving car for the next 15 seconds. A rule-based planner '
    'drives with the parameters of the behavior you choose: gap (the minimum distance kept to the vehicle '
    'ahead, m), headway (s), accel and decel (the largest acceleration and braking, m/s^2), TTC (the '
    'time-to-collision that triggers an emergency brake, s), offsets (side paths besides the lane centre, m) '
    'and speed (a factor on the speed limit). A larger gap, headway or TTC and a lower speed are safer near '
    'pedestrians and in dense or slow traffic, but make less progress; a higher accel and speed make more '
    'progress with less margin; wider offsets give room to pass stopped cars and obstacles.\n'
    'You get the scene; "Similar:" the most similar past scenes from memory, nearest first, each as its '
    'scenario type (named once for a run of one type), the candidate that scored best there and its gain over '
    'the default in points; "Proven:" '
    'behaviors that memory proved for this kind of scene; "Evidence:" candidates with the gain over the '
    'default that memory estimates from the similar scenes, in points, and how many scenes measured it. '
    'The candidates are the presets and any behavior '
    'listed after the scene with its letter. Think: situation, risks, what the similar scenes taught, choice. '
    'Prefer a behavior that won in similar scenes, that memory proved or with a large, well-measured '
    'estimate; keep A (default) when nothing beat '
    'it. Answer with one JSON object: {"choice": "<letter>", "why": "<short reason>"}.\n'
    'Example 1. Scene: Ego 6.0 m/s, braking. No lead. Near: 2 pedestrians. 2 pedestrians at crosswalk, '
    'nearest 8 m ahead (walking). Similar: waiting_for_pedestrian_to_cross B +6.3, B +4.0. '
    'Answer: {"choice": "B", "why": "pedestrians ahead and similar scenes won with cautious"}\n'
    'Example 2. Scene: Ego 12.0 m/s, holding speed. Lead vehicle 40 m, closing -0.5 m/s. '
    'Similar: following_lane_with_lead A +0.0, A +0.0. '
    'Answer: {"choice": "A", "why": "nothing beat the default in similar scenes"}\n'
    'Example 3. Scene: Ego 3.0 m/s, accelerating. Stopped vehicle 15 m ahead. '
    'Similar: behind_long_vehicle, stopping_with_lead. Evidence: F +7.5 (12), D +2.0 (12), A +0.0. '
    'Answer: {"choice": "F", "why": "F gains most over the default in many similar scenes"}\n'
)


class PromptError(ConfigError):
    """The prompt cannot fit the token budget even after every truncation step."""


@dataclass(frozen=True)
class Prompt:
    prefix: str  # static: evaluated once per model, its KV state reused
    body: str  # per decision; ends with the answer's JSON opening
    tokens: int  # prefix + body, counted by the backend's tokenizer (or the estimate)
    examples: int  # few-shot examples kept after truncation
    truncated: tuple[str, ...]  # the truncation steps applied

    @property
    def text(self) -> str:
        return self.prefix + self.body

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:12]


def describe_behavior(b: BehaviorParameters, units: bool = True) -> str:
    """A behavior's parameters in the prompt's words (all of them for the default, else what differs).

    ``units=False`` is the body's form (the prefix explains the units once): no units, and symmetric offsets
    as their magnitudes (``offsets +-1/2``): Gemma's tokenizer spends a token on every digit and sign, and a
    grid-made candidate cost about 40 body tokens in the long form, 20 in this one.
    """
    parts = []
    for field, label, unit in (
        ('min_gap', 'gap', ' m'),
        ('headway_time', 'headway', ' s'),
        ('accel_max', 'accel', ''),
        ('decel_max', 'decel', ''),
        ('ttc_brake_time', 'TTC', ' s'),
        ('target_speed_scale', 'speed', 'x'),
    ):
        value = getattr(b, field)
        if b == _DEFAULT or value != getattr(_DEFAULT, field):
            parts.append(f'{label} {value:g}{unit if units else ""}')
    if b == _DEFAULT or b.lateral_offsets != _DEFAULT.lateral_offsets:
        parts.append(_offsets(b.lateral_offsets, units))
    if b.speed_limit_fractions != _DEFAULT.speed_limit_fractions:
        parts.append(f'{len(b.speed_limit_fractions)} speed levels up to {max(b.speed_limit_fractions):g}')
    return ', '.join(parts) or 'as default'


def _offsets(offsets: tuple[float, ...], units: bool) -> str:
    if not offsets:
        return 'no offsets'
    magnitudes = sorted({abs(o) for o in offsets})
    if not units and sorted(offsets) == sorted([-m for m in magnitudes] + magnitudes):
        return 'offsets +-' + '/'.join(f'{m:g}' for m in magnitudes)
    return 'offsets ' + '/'.join(f'{o:+g}' for o in offsets) + (' m' if units else '')


def wrap(template: str, system: str) -> tuple[str, str, str]:
    """(prefix head, body head, body tail) of a template: ``plain`` text or ChatML (SmolLM2-Instruct)."""
    if template == 'chatml':
        return f'<|im_start|>system\n{system}<|im_end|>\n<|im_start|>user\n', '', '<|im_end|>\n<|im_start|>assistant\n'
    return system, '', 'Answer: '


def prompt_prefix(candidates: tuple[Candidate, ...], template: str) -> str:
    presets = ''.join(f'{c.id} {c.behavior.name}: {describe_behavior(c.behavior)}.\n' for c in candidates if c.preset)
    head, _, _ = wrap(template, SYSTEM + 'Presets:\n' + presets)
    return head


def _first_sentences(text: str, n: int | None) -> str:
    parts = [p.strip() for p in text.replace('\n', ' ').split('. ') if p.strip()]
    out = '. '.join(parts if n is None else parts[:n])
    return out if out.endswith('.') else out + '.'


def _example(n: Neighbour, candidates: tuple[Candidate, ...], margin: float, sentences: int | None) -> str:
    """One few-shot example without its type (:func:`_similar` names it): (its terse description,) the
    winning candidate and its gain; the default (the first candidate) with +0.0 where nothing beat it by the
    memory's margin."""
    won, gain = neighbour_winner(n, candidates, margin)
    desc = (
        ''
        if sentences == 0 or not n.description
        else f'({_first_sentences(terse_description(n.description), sentences)}) '
    )
    return f'{desc}{won.id if won is not None else n.best_behavior.name} {gain:+.1f}'


def _kind(n: Neighbour) -> str:
    """A neighbour's scenario type as the prompt may show it: log text, so never verbatim (module doc)."""
    return n.scenario_type if n.scenario_type in SCENARIO_TYPES else OTHER_TYPE


def _similar(examples, candidates, margin, sentences) -> str:
    """The examples, nearest first; a run of examples of one type names the type once (its name is 5-20
    tokens): ``type A +0.0, F +12.5; other_type B +4.0``."""
    groups: list[tuple[str, list[str]]] = []
    for n in examples:
        text = _example(n, candidates, margin, sentences)
        kind = _kind(n)
        if groups and groups[-1][0] == kind:
            groups[-1][1].append(text)
        else:
            groups.append((kind, [text]))
    return '; '.join(f'{t} ' + ', '.join(items) for t, items in groups) or 'none'


def _evidence(candidates: tuple[Candidate, ...]) -> str:
    """The estimated candidates, best first, each ``id +gain (support)``: those offered for their estimate
    (non-presets) and the presets estimated above the default, then the default itself."""
    shown = [c for c in candidates[1:] if c.estimate is not None and (not c.preset or c.estimate > 0)]
    shown.sort(key=lambda c: (-c.estimate, candidates.index(c)))
    return ', '.join([*(f'{c.id} {c.estimate:+.1f} ({c.support})' for c in shown), f'{candidates[0].id} +0.0'])


def _body(scene, candidates, examples, margin, example_sentences, scene_sentences) -> str:
    """The per-decision lines. With estimates (the evidence rule) the examples name their types only and an
    ``Evidence:`` line replaces the winners and the grid behaviors' parameters: what the model weighs is then
    every neighbour's outcome under each candidate, not one neighbour's search winner."""
    evidence = any(c.estimate is not None for c in candidates)
    if evidence:
        types = list(dict.fromkeys(_kind(n) for n in examples))
        similar = ', '.join(types) or 'none'
    else:
        similar = _similar(examples, candidates, margin, example_sentences)
    lines = [f'Scene: {_first_sentences(scene, scene_sentences)}\n', f'Similar: {similar}.\n']
    if evidence:
        lines.append(f'Evidence: {_evidence(candidates)}.\n')
    proven = [c for c in candidates if c.proven]
    if proven:
        lines.append('Proven: ' + '; '.join(f'{c.id} in {c.proven} {c.gain:+.1f}' for c in proven) + '.\n')
    if not evidence:
        for c in candidates:
            if not c.preset:
                lines.append(f'{c.id}: {describe_behavior(c.behavior, units=False)}.\n')
    return ''.join(lines)


def build_prompt(
    description: str,
    retrieval: Retrieval,
    candidates: tuple[Candidate, ...],
    *,
    template: str,
    order: str,
    max_examples: int,
    example_sentences: int,
    scene_sentences: int,
    budget: int,
    count_tokens: Callable[[str], int],
) -> Prompt:
    """The prompt for one decision, shortened to ``budget`` tokens in the module's documented order."""
    prefix = prompt_prefix(candidates, template)
    _, body_head, body_tail = wrap(template, '')
    tail = body_tail + answer_opening(order)
    scene = terse_description(description)
    examples = list(retrieval.neighbours[:max_examples])
    ex_sent: int | None = None if example_sentences < 0 else example_sentences
    scene_sent: int | None = scene_sentences or None
    steps: list[str] = []
    prefix_tokens = count_tokens(prefix)
    while True:
        body = body_head + _body(scene, candidates, examples, retrieval.margin, ex_sent, scene_sent) + tail
        tokens = prefix_tokens + count_tokens(body)
        if tokens <= budget:
            return Prompt(prefix, body, tokens, len(examples), tuple(steps))
        if len(examples) > 1:
            examples.pop()
            step = 'drop farthest examples'
        elif (ex_sent is None or ex_sent > 0) and examples:
            ex_sent = 0
            step = 'shorten examples'
        elif scene_sent is None or scene_sent > 1:
            scene_sent = (scene.count('. ') + 1 if scene_sent is None else scene_sent) - 1
            scene_sent = max(scene_sent, 1)
            step = 'shorten scene'
        elif examples:
            examples.pop()
            step = 'drop last example'
        else:
            raise PromptError(
                f'the prompt needs {tokens} tokens even after truncation, over the budget of {budget} '
                '(raise prompt_tokens / n_ctx)'
            )
        if step not in steps:
            steps.append(step)


def estimate_tokens(text: str) -> int:
    """Token count without a tokenizer (memory_vote, the openai backend): ~3.5 characters a token."""
    return int(len(text) / 3.5) + 1
