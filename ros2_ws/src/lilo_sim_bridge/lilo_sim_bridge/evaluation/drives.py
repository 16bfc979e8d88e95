"""Drives that one behavior decides alone, kept so that another evaluation choosing the same behavior reuses them.

A PDM-Closed run drives one behavior from the first tick to the last. So does LiloDriver: it decides every
15 s, a scenario lasts 15 s, and its one decision falls on the first tick, before it plans; from there the
run is PDM-Closed with the chosen behavior. Every evaluation that drives a scenario with the same behavior
drives it identically: PDM-Closed itself, LiloDriver's initial and evolved memories, an ablation variant, a
rerun after a change to the rule, and the library of every behavior on every scored scenario (the rivals'
best fixed and oracle, :mod:`lilo_memory.library_runs`). A planner says so through

    fixed_drive(planner_input, last_time_us) -> key | None

called on the first tick instead of its first :meth:`compute_trajectory` step: LiloDriver makes its
decision there. The key (:func:`lilo_planner.pdm.planner.drive_key`) names what decides the rest of the run
besides the scenario and the scored code: the PDM-Closed variant and the behavior's values; None where the
run holds more than one decision. The runner then takes the drive from the folder when it holds it, and
simulates (and stores) it otherwise: the record is the same, score, sub-scores, statistics and ego path
(``test_drive_cache.py``, which also checks a LiloDriver drive against the library's run of its behavior),
and only its timing says ``drive: reused``. The decisions, the planner's options and the identity are
always this run's own.

A folder holds ``<token>.json`` per scenario, ``{format, token, log_name, code_version, drives: {key:
fields}}``, written atomically. A file is trusted only for the same log and the same code version
(:func:`lilo_common.code_version.code_version`: the simulator, the metrics, the planner, the core); a drive of
older code is simulated again and the file replaced.
"""

from __future__ import annotations

import json
from pathlib import Path

from lilo_common.atomic import write_text_atomic
from lilo_common.code_version import code_version
from lilo_common.errors import DataError
from lilo_sim_bridge.evaluation.results import DRIVE_FIELDS

FORMAT = 1


class DriveCache:
    """The drives of a folder (module doc); the folder is made on the first store."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.code = code_version()

    def get(self, token: str, log_name: str, key: str) -> dict | None:
        """The stored drive fields of ``key`` on the scenario, or None."""
        path = self.folder / f'{token}.json'
        drive = self._drives(path, log_name).get(key)
        if drive is not None and (not isinstance(drive, dict) or any(f not in drive for f in DRIVE_FIELDS)):
            raise DataError(
                f'{path}: drive {key!r} lacks one of {", ".join(DRIVE_FIELDS)}; delete the file to drive again'
            )
        return drive

    def put(self, token: str, log_name: str, drives: dict[str, dict]) -> None:
        """Keep ``drives`` ({key: a record or its drive fields}) of the scenario beside those the file holds."""
        path = self.folder / f'{token}.json'
        drives = {**self._drives(path, log_name), **{k: {f: d[f] for f in DRIVE_FIELDS} for k, d in drives.items()}}
        payload = {'format': FORMAT, 'token': token, 'log_name': log_name, 'code_version': self.code, 'drives': drives}
        self.folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(payload, sort_keys=True))

    def _drives(self, path: Path, log_name: str) -> dict:
        if not path.is_file():
            return {}
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DataError(f'{path}: not a drive file ({exc}); delete it to drive its scenario again') from None
        if not isinstance(data, dict) or not isinstance(data.get('drives'), dict):
            raise DataError(f'{path}: not a drive file (no drives object); delete it to drive its scenario again')
        if data.get('code_version') != self.code or data.get('log_name') != log_name:
            return {}
        return data['drives']
