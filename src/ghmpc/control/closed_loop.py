"""Closed-loop runner: controller sees the forecast, the plant sees the weather.

Results are written as the run goes: every ``chunk_steps`` steps a Parquet part
(``trajectory.parts/part-NNNNN.parquet``) and a checkpoint (``checkpoint.npz``, written to a
temporary file and renamed, so a kill never leaves a half-written checkpoint). ``resume=True``
continues a killed run from its last checkpoint; because the plant, the controller and its warm
start are restored exactly, the resumed trajectory is identical to an uninterrupted one.

SIGINT and SIGTERM (:mod:`ghmpc.interrupt`) stop the loop between two steps: the step in
progress is discarded (a solve that the signal reached is not recorded, as a fallback or
otherwise), the steps done since the last checkpoint are written as a part with a checkpoint
of their own, and :class:`~ghmpc.interrupt.RunInterrupted` is raised. The checkpoint holds the
wall time spent so far (``wall_s``), so a resumed run's wall time is the sum of its pieces.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ghmpc import interrupt
from ghmpc.control.base import Controller, Forecast
from ghmpc.errors import GhmpcError, ParameterError, ResultWriteError, SolverError
from ghmpc.model.model import GreenhouseModel
from ghmpc.sim.simulator import PlantSimulator, trajectory_frame

log = logging.getLogger(__name__)

SOLVER_COLUMNS = ("solve_time_s", "cpu_time_s", "solver_status", "iterations", "converged",
                  "fallback")
#: Prefixes of a decision's ``info`` entries kept as trajectory columns: the solver's
#: multipliers (``lam_*``, ``shadow_*``) and the plan's own ledger of the applied interval
#: (``plan_*``, EUR), to compare what a plan promised with what the plant delivered.
RECORDED_INFO = ("lam_", "shadow_", "plan_", "kkt_")


@dataclass
class Series:
    """Time series a run needs, on the model grid (one row per grid point).

    ``disturbances`` (m, 7), ``price`` (m,) [EUR/kWh], ``carbon_intensity`` (m,)
    [gCO2eq/kWh], ``signals`` (m,) each: any other stage signal by name (``gas_price``
    [EUR/kWh]), with ``m >= n_steps + horizon + 1`` for the forecast.
    """

    times: pd.DatetimeIndex
    disturbances: np.ndarray
    price: np.ndarray
    carbon_intensity: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        m = len(self.times)
        for name in ("disturbances", "price", "carbon_intensity"):
            arr = np.asarray(getattr(self, name), float)
            if arr.shape[0] != m:
                raise ParameterError(f"series {name} rows", arr.shape[0], f"{m} (one per grid point)")
            setattr(self, name, arr)
        for name, values in list(self.signals.items()):
            arr = np.asarray(values, float)
            if arr.shape != (m,):
                raise ParameterError(f"series {name} rows", arr.shape[0], f"{m} (one per grid point)")
            self.signals[name] = arr

    def window(self, k: int, length: int) -> dict[str, np.ndarray]:
        """The extra :attr:`signals` over grid points ``k .. k + length - 1``."""
        return {name: arr[k: k + length] for name, arr in self.signals.items()}


@dataclass
class ClosedLoopResult:
    frame: pd.DataFrame
    x_final: np.ndarray
    wall_s: float
    resumed_from: int = 0
    stats: dict[str, float] = field(default_factory=dict)


def _write_failed(path: Path, tmp: Path, exc: OSError) -> ResultWriteError:
    """Remove the half-written ``tmp`` and say what failed; ``path`` itself is untouched."""
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass
    return ResultWriteError(exc.errno, f"cannot write {path}: {exc.strerror or exc}; the parts and "
                            "the checkpoint written before are intact: free space and continue "
                            "with --resume")


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise _write_failed(path, tmp, exc) from exc


def _save_checkpoint(out: Path, k: int, x: np.ndarray, ctrl_state: dict[str, np.ndarray],
                     run_hash: str, wall_s: float) -> None:
    import io

    buf = io.BytesIO()
    arrays: dict[str, Any] = {f"ctrl_{key}": val for key, val in ctrl_state.items()}
    np.savez(buf, k=np.array(k), x=x, run_hash=np.array(run_hash), wall_s=np.array(wall_s),
             **arrays)
    _atomic_write_bytes(out / "checkpoint.npz", buf.getvalue())


def _write_part(out: Path, index: int, rows: list[dict[str, object]]) -> None:
    parts = out / "trajectory.parts"
    parts.mkdir(parents=True, exist_ok=True)
    _replace_part(parts / f"part-{index:05d}.parquet", pd.DataFrame(rows))


def _replace_part(path: Path, frame: pd.DataFrame) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except OSError as exc:
        raise _write_failed(path, tmp, exc) from exc


def _keep_parts_before(out: Path, k: int) -> int:
    """Keep the rows of steps ``< k`` in the parts on disk, in order, and return how many parts
    hold them: parts written after the checkpoint (a kill between part and checkpoint) are
    removed, one reaching past ``k`` is cut. Parts are numbered in the order written; since a
    stopped run writes a part of the steps it did, they need not be whole chunks."""
    kept = 0
    for part in sorted((out / "trajectory.parts").glob("part-*.parquet")):
        steps = pd.read_parquet(part, columns=["step"])["step"].to_numpy()
        if steps.size == 0 or steps[0] >= k:
            part.unlink()
            continue
        if steps[-1] >= k:
            frame = pd.read_parquet(part)
            _replace_part(part, frame[frame["step"] < k])
        if part.name != f"part-{kept:05d}.parquet":
            os.replace(part, part.with_name(f"part-{kept:05d}.parquet"))
        kept += 1
    return kept


def _stored_chunk_steps(out: Path, default: int) -> int:
    try:
        stored = json.loads((out / "run.json").read_text(encoding="utf-8")).get("chunk_steps")
    except (OSError, ValueError, AttributeError):
        return default
    if isinstance(stored, int) and stored >= 1 and stored != default:
        log.info("resuming with the chunk size of the stopped run (%d steps, not %d)", stored,
                 default)
        return stored
    return default


def key_hash(key: dict[str, object]) -> str:
    """The short hash of a run key that a checkpoint carries."""
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _differences(out: Path, key: dict[str, object]) -> str:
    """``dt: 300.0 in the checkpoint's run, 240.0 now; ...`` from ``out/run.json``."""
    try:
        stored = json.loads((out / "run.json").read_text(encoding="utf-8"))["run_key"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    norm = json.loads(json.dumps(key, default=str))
    diff = [f"{k}: {stored.get(k)!r} there, {norm.get(k)!r} now"
            for k in sorted(set(stored) | set(norm)) if stored.get(k) != norm.get(k)]
    return "; ".join(diff)


def run_closed_loop(
    model: GreenhouseModel,
    controller: Controller,
    plant: Series,
    forecast: Series,
    n_steps: int,
    x0: np.ndarray,
    dt: float,
    *,
    u0: np.ndarray | None = None,
    out_dir: str | Path | None = None,
    resume: bool = False,
    chunk_steps: int = 360,
    run_key: dict[str, object] | None = None,
    earlier_keys: tuple[dict[str, object], ...] = (),
    progress: Callable[[int, int], None] | None = None,
    on_row: Callable[[dict[str, object]], None] | None = None,
    plant_rtol: float = 1e-7,
    forecaster: Any = None,
) -> ClosedLoopResult:
    """Run ``n_steps`` of feedback control.

    Parameters
    ----------
    plant, forecast
        What the plant experiences and what the controller is told (may be the same series).
    x0
        Initial plant state.
    u0
        Input applied before the first step (move penalties), default zeros.
    out_dir
        Folder for parts and checkpoints; ``None`` keeps everything in memory.
    resume
        Continue from ``out_dir/checkpoint.npz``; the run settings (``run_key``) must match.
    earlier_keys
        Keys the same run had in checkpoints of earlier versions (also accepted on resume).
    progress
        Called as ``progress(done, total)`` after each step.
    on_row
        Called with each step's recorded row (state, input, solver columns) as it is done.

    Raises
    ------
    ghmpc.interrupt.RunInterrupted
        On SIGINT/SIGTERM (main thread), after the checkpoint of the steps done is written.
    forecaster
        A :class:`ghmpc.control.forecast.ForecastSource` whose ``window(k, horizon)`` is what
        the controller is told (``docs/forecasts.md``); ``None``: slices of ``forecast``.
    """
    horizon = int(getattr(controller, "horizon", 0))
    if n_steps < 1:
        raise ParameterError("steps", n_steps, "at least 1")
    if len(plant.times) < n_steps + 1:
        raise ParameterError("plant series rows", len(plant.times), f">= {n_steps + 1}")
    if len(forecast.times) < n_steps + horizon + 1:
        raise ParameterError("forecast series rows", len(forecast.times),
                             f">= n_steps + horizon + 1 = {n_steps + horizon + 1}")
    u_prev = np.zeros(model.n_u) if u0 is None else np.asarray(u0, float)
    run_hash = key_hash(run_key or {})
    out = Path(out_dir) if out_dir is not None else None
    sim = PlantSimulator(model, dt, rtol=plant_rtol, atol=plant_rtol)
    x = np.asarray(x0, float).copy()
    k_start = 0
    n_parts = 0  # parts on disk that the checkpoint covers
    wall_before = 0.0  # wall time of the stopped pieces of a resumed run
    controller.reset(x, u_prev)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        ck = out / "checkpoint.npz"
        if resume and ck.exists():
            # the parts on disk are numbered in the chunk size they were written with
            chunk_steps = _stored_chunk_steps(out, chunk_steps)
            try:
                with np.load(ck) as npz:
                    data = {key: np.array(val) for key, val in npz.items()}
                saved_hash, k_start, x = str(data["run_hash"]), int(data["k"]), data["x"]
            except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
                raise ParameterError(
                    "resume", str(ck), "a readable checkpoint written by ghmpc",
                    f"the checkpoint is damaged ({type(exc).__name__}); drop --resume to start "
                    "the run again") from None
            if saved_hash not in (run_hash, *(key_hash(k) for k in earlier_keys)):
                diff = _differences(out, run_key or {})
                raise ParameterError(
                    "resume", str(out), "a folder written by the same run settings",
                    "the checkpoint belongs to another run"
                    + (f" ({diff})" if diff else "")
                    + "; use --overwrite to replace it, a new --out, or drop --resume")
            state = {k[5:]: v for k, v in data.items() if k.startswith("ctrl_")}
            if hasattr(controller, "set_state"):
                controller.set_state(state)
            wall_before = float(data["wall_s"]) if "wall_s" in data else 0.0
            n_parts = _keep_parts_before(out, k_start)
            log.info("resuming %s at step %d of %d", out, k_start, n_steps)
        elif not resume:
            for stale in (out / "trajectory.parts").glob("part-*.parquet"):
                stale.unlink()
            if ck.exists():
                ck.unlink()
        (out / "run.json").write_text(json.dumps({"run_hash": run_hash, "run_key": run_key or {},
                                                  "n_steps": n_steps, "dt": dt,
                                                  "chunk_steps": chunk_steps}, indent=2,
                                                 default=str))
    foresee = getattr(controller, "foresee", None)
    if foresee is not None:  # a controller told the plant's own series (the clairvoyant bound)
        foresee(plant, n_steps)
    t_wall = time.perf_counter()
    rows: list[dict[str, object]] = []
    memory_rows: list[dict[str, object]] = []
    part_index = n_parts
    get_state = getattr(controller, "get_state", None)  # controllers that can checkpoint

    def flush(done: int, state: dict[str, np.ndarray]) -> None:
        nonlocal part_index, rows
        assert out is not None
        _write_part(out, part_index, rows)
        part_index += 1
        _save_checkpoint(out, done, x, state, run_hash, wall_before + time.perf_counter() - t_wall)
        rows = []

    def stop(k: int, signum: int, state: dict[str, np.ndarray]) -> interrupt.RunInterrupted:
        """Keep steps ``< k`` (``x`` is the state at ``k``) and say where the run stopped."""
        saved = False
        if out is not None:
            if rows:
                flush(k, state)
            saved = (out / "checkpoint.npz").exists()
        return interrupt.RunInterrupted(signum, step=k, n_steps=n_steps, checkpoint=saved)

    with interrupt.deferred():
        for k in range(k_start, n_steps):
            # the controller as it is before step k: what a checkpoint at k must hold
            before = get_state() if get_state is not None and out is not None else {}
            try:
                if interrupt.requested():
                    raise interrupt.RunInterrupted(interrupt.requested())
                fc = (forecaster.window(k, horizon) if forecaster is not None else
                      Forecast(forecast.disturbances[k: k + horizon + 1],
                               forecast.price[k: k + horizon + 1],
                               forecast.carbon_intensity[k: k + horizon + 1],
                               forecast.window(k, horizon + 1)))
                dec = controller.decide(k, x, fc)
                if interrupt.requested():  # the signal came during the solve: discard it
                    raise interrupt.RunInterrupted(interrupt.requested())
                u = np.clip(np.asarray(dec.u, float), 0.0, 100.0)
                row: dict[str, object] = {
                    "step": k, **{f"x{j}": float(x[j]) for j in range(len(x))},
                    **{f"u{j}": float(u[j]) for j in range(model.n_u)},
                    "solve_time_s": dec.solve_time_s, "cpu_time_s": dec.cpu_time_s,
                    "solver_status": dec.status, "iterations": dec.iterations,
                    "converged": dec.converged, "fallback": dec.fallback,
                    **{key: float(val) for key, val in (dec.info or {}).items()
                       if key.startswith(RECORDED_INFO)}}
                try:
                    x_next = sim.step(x, u, plant.disturbances[k])
                except SolverError as exc:
                    raise SolverError(f"plant failed at step {k}: {exc}") from exc
            except KeyboardInterrupt as exc:
                signum = getattr(exc, "signum", interrupt.signal.SIGINT)
                raise stop(k, signum, before) from None
            x = x_next
            rows.append(row)
            if on_row is not None:
                on_row(row)
            if progress is not None:
                progress(k + 1, n_steps)
            done = k + 1
            if out is not None and (done % chunk_steps == 0 or done == n_steps):
                flush(done, get_state() if get_state is not None else {})
            elif out is None:
                memory_rows.extend(rows)
                rows = []
    wall = wall_before + time.perf_counter() - t_wall
    if out is not None:
        parts = sorted((out / "trajectory.parts").glob("part-*.parquet"))
        raw = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
    else:
        raw = pd.DataFrame(memory_rows)
    if len(raw) != n_steps or not (raw["step"].to_numpy() == np.arange(n_steps)).all():
        raise GhmpcError(f"trajectory parts in {out} are inconsistent: {len(raw)} rows for {n_steps} steps")
    states = np.vstack([raw[[f"x{j}" for j in range(len(x))]].to_numpy(), x.reshape(1, -1)])
    inputs = raw[[f"u{j}" for j in range(model.n_u)]].to_numpy()
    frame = trajectory_frame(model, plant.times[: n_steps + 1], states, inputs,
                             plant.disturbances[: n_steps + 1])
    for c in SOLVER_COLUMNS:
        col = raw[c].tolist() + [None]
        frame[c] = pd.Series(col, dtype="object" if c == "solver_status" else None)
    for c in [c for c in raw.columns if c.startswith(RECORDED_INFO)]:
        frame[c] = pd.Series(raw[c].tolist() + [None], dtype=float)
    frame["price"] = plant.price[: n_steps + 1]
    frame["carbon_intensity"] = plant.carbon_intensity[: n_steps + 1]
    for name, arr in plant.signals.items():
        frame[name] = arr[: n_steps + 1]
    stats = dict(getattr(controller, "stats", {}) or {})
    return ClosedLoopResult(frame, x, wall, k_start, stats)
