"""The one result-record schema, its one writer and reader, and the one place 0–1 becomes 0–100.

A scenario's result lives in ``OUT/scenarios/<planner>/<token>.json`` (per planner, so two planners
evaluated into one OUT never overwrite each other's records) and is written atomically as the scenario
finishes, by the evaluation runner and by the sim_bridge node alike. Every record holds ``planner``,
``token``, ``scenario_type``, ``log_name``, ``map_name`` and ``status``; an ``ok`` record adds ``score``
(CLS-NR in [0, 1]), ``metrics`` (each in [0, 1] or null), ``statistics``, ``expert_path``, ``ego_path``;
a ``failed`` one adds ``reason``. ``planner_options`` (the factory's options, e.g. LiloDriver's memory; ``{}``
when absent) tells ``--resume`` which records a run with other options must not reuse. Scores are 0–1 in
records and 0–100 (:func:`to_percent`) in the summary,
the report and the scenario-result message. Non-finite numbers are refused when writing (JSON has none).

:class:`OutputLock` keeps a second evaluation out of an OUT folder that one is writing (an advisory lock
the kernel drops when the holder dies, even by SIGKILL).
"""

from __future__ import annotations

import fcntl
import json
import logging
import math
import os
from pathlib import Path
from typing import ClassVar

from lilo_common.atomic import write_text_atomic
from lilo_common.errors import ConfigError, DataError
from lilo_sim_bridge.metrics import aggregate

SCENARIOS_DIR = 'scenarios'
SUMMARY = 'summary.json'
LOCK_FILE = '.lilo-eval.lock'
STATUSES = ('ok', 'failed')
#: Fields every record has (str each).
IDENTITY = ('planner', 'token', 'scenario_type', 'log_name', 'map_name')
PATH_DECIMALS = 2
SCORE_SCALE = 100.0

log = logging.getLogger(__name__)


def to_percent(score: float | None) -> float | None:
    """CLS-NR (or a per-type score) in [0, 1] as reported: 0–100, rounded to 6 decimals."""
    return None if score is None else round(SCORE_SCALE * float(score), 6)


def write_json_atomic(path: Path, data) -> Path:
    """JSON, atomically; NaN or infinity anywhere is a DataError naming the file (never bare ``NaN``)."""
    try:
        text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False)
    except ValueError as err:
        raise DataError(f'{path}: refusing to write a non-finite number ({err})') from None
    return write_text_atomic(path, text)


def scenario_dir(out: Path, planner: str) -> Path:
    if not planner or '/' in planner or planner.startswith('.'):
        raise ConfigError(f'planner name {planner!r} cannot name a results folder')
    return Path(out) / SCENARIOS_DIR / planner


def scenario_path(out: Path, planner: str, token: str) -> Path:
    return scenario_dir(out, planner) / f'{token}.json'


def _path(points) -> list[list[float]]:
    return [[round(float(x), PATH_DECIMALS), round(float(y), PATH_DECIMALS)] for x, y in points]


def identity(planner: str, token: str, scenario_type: str, log_name: str, map_name: str) -> dict:
    return dict(zip(IDENTITY, (planner, token, scenario_type, log_name, map_name)))


def ok_record(planner: str, scenario, history, metrics: dict, **extra) -> dict:
    """The record of a finished scenario: ``metrics`` is ``compute_metrics``' dict; ``extra`` adds fields
    (timing, behavior, iterations, fallback ticks)."""
    return drive_record(planner, scenario, drive_fields(history, metrics), **extra)


#: the fields of a record that its drive decides (:func:`drive_fields`), all a kept drive holds
DRIVE_FIELDS = ('score', 'metrics', 'statistics', 'ego_path')


def drive_fields(history, metrics: dict) -> dict:
    """What the drive itself decides in a record: the score, the sub-scores, the statistics and the ego path."""
    return {
        'score': float(metrics['score']),
        'metrics': metrics['scores'],
        'statistics': metrics['statistics'],
        'ego_path': _path(history.ego_states[:, :2]),
    }


def drive_record(planner: str, scenario, drive: dict, **extra) -> dict:
    """The record of a finished scenario from its :func:`drive_fields` (a drive simulated now or reused)."""
    return {
        **identity(planner, scenario.token, scenario.scenario_type, scenario.log_name, scenario.map_name),
        'status': 'ok',
        **{f: drive[f] for f in DRIVE_FIELDS},
        'expert_path': _path((s.x, s.y) for s in scenario.expert_trajectory),
        **extra,
    }


def failed_record(base: dict, reason: str) -> dict:
    return {**{k: base[k] for k in IDENTITY}, 'status': 'failed', 'reason': str(reason)}


def _unit(value, where: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataError(f'{where} must be a finite number, got {value!r}')
    if not 0.0 <= value <= 1.0:
        raise DataError(f'{where} = {value!r} is outside [0, 1]')


def check_record(data, source) -> dict:
    """``data`` if it is a valid record, else DataError naming ``source`` and what is wrong."""
    if not isinstance(data, dict):
        raise DataError(f'{source}: a result record must be a JSON object, got {type(data).__name__}')
    for key in (*IDENTITY, 'status'):
        if not isinstance(data.get(key), str):
            raise DataError(f'{source}: result record lacks the string field {key!r}')
    if data['status'] not in STATUSES:
        raise DataError(f'{source}: status must be one of {", ".join(STATUSES)}, got {data["status"]!r}')
    if data['status'] == 'failed':
        if not isinstance(data.get('reason'), str):
            raise DataError(f'{source}: a failed record needs a string reason')
        return data
    _unit(data.get('score'), f'{source}: score')
    metrics = data.get('metrics')
    if not isinstance(metrics, dict):
        raise DataError(f'{source}: an ok record needs a metrics object')
    for name, value in metrics.items():
        if value is not None:
            _unit(value, f'{source}: metrics.{name}')
    for key in ('expert_path', 'ego_path'):
        if not isinstance(data.get(key), list):
            raise DataError(f'{source}: an ok record needs the list {key!r}')
    if not isinstance(data.get('planner_options', {}), dict):
        raise DataError(f'{source}: planner_options must be an object')
    return data


def write_result(out: Path, record: dict) -> Path:
    """Check ``record`` and write it to ``OUT/scenarios/<planner>/<token>.json`` (atomically)."""
    path = scenario_path(out, record.get('planner', ''), record.get('token', ''))
    return write_json_atomic(path, check_record(record, path))


def load_finished(out: Path, planner: str, options: dict | None = None) -> dict[str, dict]:
    """The valid records in OUT for ``planner``, by token; an unreadable or invalid file is logged and
    left out (``--resume`` redoes its scenario and overwrites it). With ``options``, only the records of a run
    with exactly these planner options."""
    done = {}
    folder = scenario_dir(out, planner)
    if not folder.is_dir():
        return done
    for p in sorted(folder.glob('[!.]*.json')):  # not the hidden temp files of a write in progress
        try:
            data = check_record(json.loads(p.read_text()), p)
        except (OSError, ValueError, DataError) as err:
            log.warning('ignoring result file %s: %s', p, err)
            continue
        if data['planner'] == planner and p.stem == data['token']:
            if options is None or data.get('planner_options', {}) == options:
                done[data['token']] = data
    return done


def check_one_planner(out: Path, planner: str) -> None:
    """ConfigError if OUT holds another planner's evaluation: records are per planner, but OUT/summary.json
    and OUT/report.md are one planner's, and a second planner would overwrite the first one's."""
    out = Path(out)
    others = set()
    if (out / SCENARIOS_DIR).is_dir():
        others = {p.name for p in (out / SCENARIOS_DIR).iterdir() if p.name != planner and any(p.glob('[!.]*.json'))}
    try:
        summary = json.loads((out / SUMMARY).read_text())
    except (OSError, ValueError):
        summary = None
    if isinstance(summary, dict) and isinstance(summary.get('planner'), str) and summary['planner'] != planner:
        others.add(summary['planner'])
    if others:
        raise ConfigError(
            f'{out} holds the evaluation of planner {", ".join(sorted(others))}: its summary.json and report.md '
            f'would be overwritten; evaluate {planner} into another --out'
        )


def build_summary(planner: str, split: str | None, results: list[dict]) -> dict:
    """summary.json: final_score and per_type on 0–100, failed scenarios by token, every metric value."""
    results = sorted(results, key=lambda r: r['token'])
    ok = [r for r in results if r['status'] == 'ok']
    agg = aggregate((r['scenario_type'], r['score']) for r in ok)
    return {
        'planner': planner,
        'split': split,
        'final_score': to_percent(agg['final_score']) if ok else None,
        'per_type': {t: to_percent(s) for t, s in agg['per_type'].items()},
        'per_type_count': agg['per_type_count'],
        'num_scenarios': len(ok),
        'num_failed': len(results) - len(ok),
        'failed': {r['token']: r['reason'] for r in results if r['status'] != 'ok'},
        'scenarios': {
            r['token']: {
                'scenario_type': r['scenario_type'],
                'log_name': r['log_name'],
                'score': r.get('score'),
                'metrics': r.get('metrics', {}),
            }
            for r in results
        },
    }


class OutputLock:
    """Exclusive use of an OUT folder for one evaluation; a second one gets a ConfigError naming the holder.

    ``fcntl.flock`` on ``OUT/.lilo-eval.lock``: the kernel releases it when the holder exits or is killed,
    so a crashed run never leaves OUT locked. Re-entrant within a process (``lilo eval`` holds it around the
    evaluation and the report, and the evaluation takes it again). Other writers reuse it with their own
    lock file and refusal (``BUSY``, formatted with ``target`` and ``holder``): the memory's writer lock.
    """

    BUSY: ClassVar[str] = '{target} is being written by another evaluation ({holder}); wait for it or use another --out'
    _held: ClassVar[dict[Path, int]] = {}

    def __init__(self, out: Path, what: str, lock_path: Path | None = None):
        self.path = Path(lock_path or Path(out) / LOCK_FILE).absolute()
        self.target = Path(out).absolute()
        self.what = what
        self._fd: int | None = None
        self._nested = False

    def __enter__(self) -> OutputLock:
        if self.path in self._held:
            self._held[self.path] += 1
            self._nested = True
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 512, 0).decode(errors='replace').strip() or 'another process'
            os.close(fd)
            raise ConfigError(self.BUSY.format(target=self.target, holder=holder)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f'pid {os.getpid()}, {self.what}'.encode(), 0)
        self._fd = fd
        self._held[self.path] = 1
        return self

    def __exit__(self, *exc) -> None:
        self._held[self.path] -= 1
        if self._nested:
            return
        del self._held[self.path]
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.close(self._fd)  # closing drops the lock
            self._fd = None
