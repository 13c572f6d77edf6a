"""Runs on disk, one folder per browser session, so that a reload loses nothing.

A browser session is named by a random id kept in the page's address (``?session=...``); a
reload opens a new Streamlit session with the same address, which finds its folder again::

    $GHMPC_APP_DIR/sessions/<session id>/runs/<NNN>-<label>/   trajectory.parquet, kpis.json,
                                                               scenario.json, report.md,
                                                               trajectory.csv, app_run.json
    $GHMPC_APP_DIR/sessions/<session id>/uploads/<sha256>/weather.csv

``$GHMPC_APP_DIR`` defaults to ``$XDG_DATA_HOME/ghmpc/app`` (``~/.local/share/ghmpc/app``). The
run's files are those ``ghmpc run --out`` writes (:func:`ghmpc.scenario.outputs.write_outputs`)
but the PNG plot (the page draws its own charts), plus the CSV and ``app_run.json`` (label,
actuator choice, wall time, site), which is written last: a folder without it is an
unfinished run and is not listed. Sessions untouched for ``$GHMPC_APP_KEEP_DAYS`` days
(default :data:`DEFAULT_KEEP_DAYS`) are removed when a new browser session starts. Nothing
here imports Streamlit.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import re
import secrets
import shutil
import time
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ghmpc.app.layers import ActuatorChoice
from ghmpc.data.meta import records
from ghmpc.errors import GhmpcError, ParameterError
from ghmpc.scenario.result import ScenarioRun
from ghmpc.scenario.settings import RunSettings

log = logging.getLogger(__name__)

#: Environment variable naming the app's data folder.
DIR_ENV = "GHMPC_APP_DIR"
#: Environment variable: days a session's folder is kept after its last change.
KEEP_DAYS_ENV = "GHMPC_APP_KEEP_DAYS"
DEFAULT_KEEP_DAYS = 30.0
#: Runs a session keeps by default (``GHMPC_APP_MAX_RESULTS``, :mod:`ghmpc.app.config`); the
#: next run asks the user to delete one first.
MAX_RUNS = 20
#: Trajectories the server process keeps in memory, over all sessions (the rest stay on disk).
FRAMES_IN_MEMORY = 16
#: Written last into a run's folder: its presence marks a finished run.
RUN_FILE = "app_run.json"
#: The files the page offers for download, by the name of the button's data.
DOWNLOAD_FILES = {"csv": "trajectory.csv", "parquet": "trajectory.parquet",
                  "kpis": "kpis.json", "scenario": "scenario.json"}
_SESSION_ID = re.compile(r"[0-9a-f]{32}")


def data_dir() -> Path:
    """The app's data folder (``$GHMPC_APP_DIR``, else under ``$XDG_DATA_HOME``)."""
    given = os.environ.get(DIR_ENV)
    if given:
        return Path(given).expanduser()
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "ghmpc" / "app"


def new_session_id() -> str:
    return secrets.token_hex(16)


def is_session_id(text: object) -> bool:
    """32 lower-case hex digits (so an id from the address never names another folder)."""
    return isinstance(text, str) and _SESSION_ID.fullmatch(text) is not None


def session_dir(session: str) -> Path:
    if not is_session_id(session):
        raise ParameterError("session id", session, "32 hexadecimal digits")
    return data_dir() / "sessions" / session


def upload_dir(session: str, digest: str) -> Path:
    """A new (or the same file's) folder for an uploaded weather file."""
    folder = session_dir(session) / "uploads" / digest[:64]
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    return folder


class StorageLimitError(GhmpcError, RuntimeError):
    """An upload or a run would fill more disk than the host allows (the message names the
    limit and what to do)."""


def folder_bytes(folder: Path) -> int:
    """Bytes of the files under ``folder`` (0 when it does not exist)."""
    total = 0
    for path in Path(folder).rglob("*"):
        try:
            if path.is_file() and not path.is_symlink():
                total += path.stat().st_size
        except OSError:  # removed meanwhile
            continue
    return total


def check_space(session: str, incoming: int, upload_mb: float, disk_mb: float) -> None:
    """Refuse ``incoming`` bytes of a new upload of ``session`` (0 for a run) when the
    session's uploads would pass ``upload_mb`` or the data folder ``disk_mb``.

    Raises
    ------
    StorageLimitError
        Naming the limit (``GHMPC_APP_UPLOAD_MB``, ``GHMPC_APP_DISK_MB``) and the figures.
    """
    mb = 2**20
    if incoming:
        kept = folder_bytes(session_dir(session) / "uploads")
        if kept + incoming > upload_mb * mb:
            raise StorageLimitError(
                f"this session keeps {kept / mb:.1f} MB of uploaded files and the new one has "
                f"{incoming / mb:.1f} MB; a session may keep {upload_mb:g} MB "
                "(GHMPC_APP_UPLOAD_MB): remove the file in layer 2 first, or use a shorter one")
    used = folder_bytes(data_dir())
    if used + incoming > disk_mb * mb:
        raise StorageLimitError(
            f"the app's disk budget is used up ({used / mb:.0f} MB of {disk_mb:g} MB, "
            "GHMPC_APP_DISK_MB): delete runs in the Results tab, or ask the host to make room")


def free_uploads(session: str, keep: Collection[str | Path] = ()) -> list[Path]:
    """Remove the session's upload folders but those holding a file of ``keep`` (the file in
    use and those of queued or running runs); returns the removed folders."""
    base = session_dir(session) / "uploads"
    kept = {Path(p).resolve().parent for p in keep if p}
    removed = []
    for folder in sorted(base.glob("*")) if base.is_dir() else []:
        if folder.is_dir() and folder.resolve() not in kept:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def keep_days() -> float:
    raw = os.environ.get(KEEP_DAYS_ENV)
    if raw is None:
        return DEFAULT_KEEP_DAYS
    try:
        return max(0.0, float(raw))
    except ValueError:
        log.warning("%s=%r is not a number of days; keeping sessions %g days", KEEP_DAYS_ENV, raw,
                    DEFAULT_KEEP_DAYS)
        return DEFAULT_KEEP_DAYS


def _last_change(folder: Path) -> float:
    stamps = [folder.stat().st_mtime]
    stamps += [p.stat().st_mtime for p in folder.glob("*/*") if p.exists()]
    return max(stamps)


def remove_old_sessions(days: float | None = None, now: float | None = None,
                        keep: str | Collection[str] | None = None) -> list[Path]:
    """Delete the session folders not changed for ``days`` (default :func:`keep_days`),
    except ``keep`` (a session id or several); returns the folders removed."""
    limit = (keep_days() if days is None else days) * 86400.0
    now = time.time() if now is None else now
    kept = {keep} if isinstance(keep, str) else set(keep or ())
    removed = []
    sessions = data_dir() / "sessions"
    for folder in sorted(sessions.glob("*")) if sessions.is_dir() else []:
        if not folder.is_dir() or not is_session_id(folder.name) or folder.name in kept:
            continue
        try:
            if now - _last_change(folder) > limit:
                shutil.rmtree(folder)
                removed.append(folder)
        except OSError as exc:  # another process removed it, or no permission: not fatal
            log.warning("could not remove the old app session %s: %s", folder, exc)
    return removed


def _slug(label: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in label).strip("_")[:40] or "run"


def new_run_dir(session: str, number: int, label: str) -> Path:
    folder = session_dir(session) / "runs" / f"{number:03d}-{_slug(label)}"
    folder.mkdir(parents=True, exist_ok=False)
    return folder


@dataclass
class StoredRun:
    """A finished run as the page shows it, read back from its folder."""

    folder: Path
    label: str
    number: int
    settings: RunSettings
    kpis: dict[str, Any]
    sources: dict[str, Any]
    choice: ActuatorChoice
    wall_s: float
    site: str
    notes: tuple[str, ...] = ()

    @property
    def slug(self) -> str:
        return _slug(self.label)

    @property
    def stamp(self) -> float:
        """When the trajectory was written (its file's modification time): with the folder,
        what the page's caches of the run are keyed by."""
        return (self.folder / "trajectory.parquet").stat().st_mtime

    @property
    def frame(self) -> pd.DataFrame:
        """The trajectory, read from the folder (the last :data:`FRAMES_IN_MEMORY` read are
        kept by the process, so a session's runs do not stay in the server's memory)."""
        path = self.folder / "trajectory.parquet"
        return _read_frame(path, path.stat().st_mtime)

    @functools.cached_property
    def model(self) -> Any:
        """The run's model (rebuilt from the settings: it holds no run-time state)."""
        from ghmpc.scenario.build import build_model

        return build_model(self.settings)

    def file(self, name: str) -> bytes:
        """The bytes of a download (:data:`DOWNLOAD_FILES`), read from the folder."""
        return (self.folder / DOWNLOAD_FILES[name]).read_bytes()


def save_run(folder: Path, label: str, number: int, run: ScenarioRun, choice: ActuatorChoice,
             wall_s: float) -> StoredRun:
    """Add the CSV and :data:`RUN_FILE` to a folder ``run_scenario(out=folder)`` wrote, and
    read the run back as the page will after a reload."""
    from ghmpc.app.layers import trajectory_csv

    (folder / "trajectory.csv").write_bytes(trajectory_csv(run.result.frame,
                                                           run.model.actuators.specs))
    meta = {"label": label, "number": number, "choice": choice.to_dict(), "wall_s": wall_s,
            "site": run.weather.location.name, "notes": list(run.weather.notes),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    tmp = folder / (RUN_FILE + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, folder / RUN_FILE)
    return load_run(folder)


def run_into(folder: Path, label: str, number: int, s: RunSettings, choice: ActuatorChoice,
             progress: Any = None, phase: Any = None) -> StoredRun:
    """A :class:`ghmpc.app.jobs.Job` target: run the scenario into ``folder`` and return it
    as read back from there (the worker writes it, so a closed page loses nothing)."""
    from ghmpc.app import layers

    t0 = time.monotonic()
    run = layers.run_app_scenario(s, choice, progress=progress, phase=phase, out=folder)
    return save_run(folder, label, number, run, choice, time.monotonic() - t0)


def load_run(folder: Path) -> StoredRun:
    meta = json.loads((folder / RUN_FILE).read_text())
    payload = json.loads((folder / "kpis.json").read_text())
    sources = records(payload.pop("sources", {}))  # the file's dicts as SourceMeta again
    payload.pop("settings", None)
    settings = RunSettings.from_dict(json.loads((folder / "scenario.json").read_text()))
    choice = choice_from_dict(meta["choice"])
    if not (folder / "trajectory.parquet").is_file():
        raise FileNotFoundError(f"no trajectory.parquet in {folder}")
    return StoredRun(folder, str(meta["label"]), int(meta["number"]), settings, payload, sources,
                     choice, float(meta["wall_s"]), str(meta["site"]),
                     tuple(meta.get("notes", ())))


def choice_from_dict(ch: dict[str, Any]) -> ActuatorChoice:
    """The inverse of :meth:`ActuatorChoice.to_dict`."""
    return ActuatorChoice(enabled=tuple(bool(v["enabled"]) for v in ch.values()),
                          scale_pct=tuple(float(v["scale_pct"]) for v in ch.values()))


@functools.lru_cache(maxsize=FRAMES_IN_MEMORY)
def _read_frame(path: Path, stamp: float) -> pd.DataFrame:
    return pd.read_parquet(path)


def load_runs(session: str) -> tuple[list[StoredRun], list[str]]:
    """The session's finished runs, oldest first, and a message per folder that could not
    be read (it is left on disk)."""
    runs, problems = [], []
    base = session_dir(session) / "runs"
    for folder in sorted(base.glob("*")) if base.is_dir() else []:
        if not (folder / RUN_FILE).exists():
            continue
        try:
            runs.append(load_run(folder))
        except (OSError, ValueError, KeyError, TypeError) as exc:  # ParameterError is a ValueError
            problems.append(f"{folder.name}: {type(exc).__name__}: {exc}")
    runs.sort(key=lambda r: r.number)
    return runs, problems


def next_number(session: str) -> int:
    """One more than the largest run number of the session's folders (finished or not)."""
    base = session_dir(session) / "runs"
    numbers = [int(p.name[:3]) for p in base.glob("*") if p.name[:3].isdigit()] \
        if base.is_dir() else []
    return max(numbers, default=0) + 1


def delete_folder(folder: Path) -> None:
    """Remove a run's folder (one of this app's: it must lie under :func:`data_dir`)."""
    folder = Path(folder).resolve()
    if data_dir().resolve() not in folder.parents:
        raise ParameterError("run folder", str(folder), f"a folder under {data_dir()}")
    shutil.rmtree(folder, ignore_errors=True)
