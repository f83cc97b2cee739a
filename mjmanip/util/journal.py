"""What a long run has finished, kept on disk as it finishes, so that an interrupted run resumes to
the same result: a :class:`RunJournal` — the run's configuration and one file per finished unit,
each written atomically (:func:`mjmanip.util.files.atomic_write_text`)."""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from .files import atomic_write_text
from .jsonio import dumps, read_json, to_jsonable

__all__ = ["RunJournal", "differences"]


class RunJournal:
    """The journal of one run in ``DIR/journal/``: ``run.json`` (the configuration the run was started
    with) and ``units/KEY.json`` per finished unit (an episode, a robot's servo run, …).

    :meth:`start` begins a fresh run (an earlier journal in ``DIR`` is cleared) or, with
    ``resume=True``, continues the one there — refused, with the differences named, when the
    configuration differs. Keys are file-name-safe strings chosen by the caller."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory) / "journal"
        self.units = self.directory / "units"

    @classmethod
    def start(cls, directory: str | Path, config: dict, *, resume: bool = False) -> "RunJournal":
        journal = cls(directory)
        if resume:
            if not (journal.directory / "run.json").is_file():
                raise ValueError(f"--resume {directory}: no interrupted run there (no journal/run.json)")
            before = read_json(journal.directory / "run.json")["config"]
            diff = differences(before, config)
            if diff:
                raise ValueError(f"--resume {directory}: the run there was started with other options: "
                                 + "; ".join(diff) + " (resume with the same options, or start a new run)")
        else:
            if journal.directory.exists():
                shutil.rmtree(journal.directory)
            atomic_write_text(journal.directory / "run.json", dumps({"config": config}, indent=1) + "\n")
        journal.units.mkdir(parents=True, exist_ok=True)
        return journal

    def _path(self, key: str) -> Path:
        if not key or any(c in key for c in "/\\\0") or key.startswith("."):
            raise ValueError(f"RunJournal: a unit key must be a plain file name, got {key!r}")
        return self.units / f"{key}.json"

    def finished(self) -> dict[str, Any]:
        """Every finished unit, by key."""
        return {p.stem: read_json(p) for p in sorted(self.units.glob("*.json"))}

    def record(self, key: str, value: Any) -> None:
        """Unit ``key`` is finished with ``value`` (plain JSON values), written atomically."""
        atomic_write_text(self._path(key), dumps(value, indent=None) + "\n")


def differences(before: dict, now: dict) -> list[str]:
    """``"name: was A, now B"`` for every key whose value differs between two configurations (as
    JSON: a tuple equals the list a journal reads back, NaN equals NaN)."""
    out = []
    for key in sorted(set(before) | set(now)):
        if not _same(before.get(key), now.get(key)):
            out.append(f"{key}: was {before.get(key)!r}, now {now.get(key)!r}")
    return out


def _canonical(value: Any) -> str:
    def ordered(x):
        if isinstance(x, dict):
            return {k: ordered(x[k]) for k in sorted(x)}
        return [ordered(v) for v in x] if isinstance(x, list) else x
    return dumps(ordered(to_jsonable(value)), indent=None)


def _same(a: Any, b: Any) -> bool:
    """Equal as they are written to a journal: a tuple and the list read back, NaN and NaN."""
    try:
        return _canonical(a) == _canonical(b)
    except (TypeError, ValueError):
        return a == b
