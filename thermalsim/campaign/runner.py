"""Run a campaign: lean, crash-safe, resumable runs on this machine or a Dask cluster.

Each simulated run executes :func:`execute_run` - in this process (one worker), on a Dask
``LocalCluster`` of spawned worker processes, or on an existing Dask cluster
(``--scheduler`` / ``DASK_SCHEDULER_ADDRESS``). A run simulates its scenario in-process
(identical to a multi-process run, tests/test_multiprocess.py) while a streaming accumulator
computes its KPIs from the messages (no read-back of the recording); its outputs come back to
the client as bytes, so workers need only the installed package and no shared filesystem.

One sweep at a time writes into a folder (`.sweep.lock`, released by the OS when the sweep
ends, even by `kill -9`). The client alone decides what is done: ``runs/<key>/`` exists only once complete (written as
``runs/.<key>.tmp-<pid>/`` and renamed), and it counts as done only if its ``kpis.json``
parses, is complete and belongs to this plan (its run id is the hash of the run's scenario).
Anything else - a left-over temporary folder, a truncated or foreign ``kpis.json`` - is named
in the log and redone. Failures are recorded with their reason in ``failures.json``.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import pandas as pd
from tqdm import tqdm

from thermalsim.campaign.plan import Campaign, RunSpec
from thermalsim.outputs import OutputError, atomic_path, ensure_dir, write_bytes, write_text

log = logging.getLogger(__name__)

RUNS_DIR = "runs"
#: a run folder's own copy of its cost (CPU, wall, counters), written with the folder, so a sweep
#: that is killed (SIGKILL, SIGTERM, the machine going down) loses no cost of a finished run
COST_FILE = "cost.json"
FAILED_DIR = "failed"
ID_COLUMNS = ["key", "date", "strategy", "controller", "spot", "error_pct", "pattern", "weather_uncertainty",
              "shared_from", "run_id"]
COST_COLUMNS = ["cpu_sim_s", "cpu_kpi_s", "cpu_total_s", "wall_s", "disk_bytes", "n_error_reports",
                "n_fallback_decisions", "n_controller_faults"]


# ---------------------------------------------------------------------------------------------
# the worker side

@dataclass
class RunOutput:
    """What a worker sends back: the run's files (name -> bytes), its KPIs and its cost."""

    key: str
    run_id: str
    ok: bool
    files: dict[str, bytes] = field(default_factory=dict)
    kpis: dict[str, Any] = field(default_factory=dict)
    cost: dict[str, float] = field(default_factory=dict)
    reason: str = ""


def streaming_kpis_for(sc: Any) -> Any:
    """A StreamingKpis observer for a scenario: the accumulator ``thermalsim replay`` would use
    (ISO assumptions by season, the building's room limits, the scenario's warm-up)."""
    from thermalsim.metrics.iso import iso_assumptions
    from thermalsim.metrics.kpis import KpiAccumulator
    from thermalsim.metrics.stream import RunInfo, StreamingKpis
    from thermalsim.scenario import TICK_S

    band = sc.comfort_band
    rooms = tuple(sc.rooms)
    info = RunInfo(run_id=sc.run_id, n_ticks=sc.n_ticks, tick_s=TICK_S, room_ids=rooms,
                   start_date=sc.sim_start.date().isoformat(), season=sc.season, t_low_c=band.t_low_c,
                   t_high_c=band.t_high_c, pmv_low=band.pmv_low, pmv_high=band.pmv_high, spot_enabled=sc.spot_enabled)
    n = len(rooms)
    acc = KpiAccumulator(TICK_S, rooms, [band.pmv_low] * n, [band.pmv_high] * n, warmup_days=sc.warmup_days,
                         iso=iso_assumptions(sc.season), t_low_c=[band.t_low_c] * n, t_high_c=[band.t_high_c] * n,
                         room_limits_c=(sc.building.room_temp_min_c, sc.building.room_temp_max_c))
    return StreamingKpis(info, acc)


def execute_run(text: str, key: str, keep_mcap: str = "all", plots: bool = False) -> RunOutput:
    """Simulate one scenario in-process with streaming KPIs; return its files and KPIs.

    Never raises for a failing run: the failure comes back with its reason (and, unless
    ``keep_mcap == "none"``, the partial recording), so one bad run cannot lose the others.
    """
    import tempfile

    from thermalsim.analysis.report import kpis_document
    from thermalsim.runtime.inprocess import run_inprocess
    from thermalsim.scenario import scenario_from_text

    cpu0, wall0 = time.process_time(), time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="thermalsim-run-") as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "scenario.toml").write_text(text, encoding="utf-8")
        files: dict[str, bytes] = {"scenario.toml": text.encode("utf-8")}
        run_id = ""
        try:
            sc = scenario_from_text(text, tmp / "scenario.toml")
            run_id = sc.run_id
            stream = streaming_kpis_for(sc)
            mcap = run_inprocess(sc, tmp / "run.mcap", progress=False, observers=[stream])
            cpu1 = time.process_time()
            acc = stream.finish()
            doc = kpis_document(acc, sc.run_id, stream.complete())
            if plots:
                from thermalsim.analysis.plot import plot_run
                from thermalsim.analysis.timeseries import write_timeseries
                from thermalsim.metrics.kpis import comfort_series
                from thermalsim.recording.reader import load_run
                run = load_run(mcap)
                comfort = comfort_series(run, acc.iso)
                write_timeseries(run, tmp / "timeseries.csv", comfort=comfort)
                plot_run(run, tmp / "plot.png", kpis=acc.result(), comfort=comfort)
                files["timeseries.csv"] = (tmp / "timeseries.csv").read_bytes()
                files["plot.png"] = (tmp / "plot.png").read_bytes()
            if keep_mcap == "all":
                files["run.mcap"] = mcap.read_bytes()
            files["kpis.json"] = (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode("utf-8")
            cpu2 = time.process_time()
            cost = {"cpu_sim_s": cpu1 - cpu0, "cpu_kpi_s": cpu2 - cpu1, "cpu_total_s": cpu2 - cpu0,
                    "wall_s": time.perf_counter() - wall0, "n_error_reports": float(stream.n_error_reports),
                    "n_fallback_decisions": float(stream.n_fallback_decisions),
                    "n_controller_faults": float(stream.n_controller_faults), "worker_pid": float(os.getpid())}
            return RunOutput(key, sc.run_id, True, files, doc["kpis"], cost)
        except Exception as exc:  # noqa: BLE001 - reported with its reason, the sweep goes on
            reason = f"{type(exc).__name__}: {exc}"
            if keep_mcap != "none":
                for p in tmp.glob("run*.mcap"):
                    files[p.name] = p.read_bytes()
            files["error.txt"] = (reason + "\n\n" + traceback.format_exc()).encode("utf-8")
            cost = {"cpu_total_s": time.process_time() - cpu0, "wall_s": time.perf_counter() - wall0}
            return RunOutput(key, run_id, False, files, {}, cost, reason)


# ---------------------------------------------------------------------------------------------
# the client side: what is done, writing results

def expected_run_id(c: Campaign, spec: RunSpec) -> str:
    from thermalsim.scenario import scenario_from_text
    return scenario_from_text(c.scenario_text(spec), "<campaign>").run_id


def read_done(run_dir: Path, run_id: str) -> dict[str, Any] | None:
    """The kpis.json document of a complete run folder, or None (with the reason logged) if
    the folder is missing, partial, corrupt or from another plan."""
    kj = run_dir / "kpis.json"
    if not run_dir.exists():
        return None
    try:
        doc = json.loads(kj.read_text(encoding="utf-8"))
    except FileNotFoundError:
        log.warning("%s: no kpis.json (partial run); redoing it", run_dir)
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        log.warning("%s: corrupt (%s); redoing the run", kj, exc)
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("kpis"), dict) or doc.get("run_id") != run_id:
        log.warning("%s: not this plan's run (run_id %r, expected %r) or malformed; redoing it", kj,
                    doc.get("run_id") if isinstance(doc, dict) else None, run_id)
        return None
    if doc.get("complete") is not True:
        log.warning("%s: the run is marked incomplete; redoing it", kj)
        return None
    return doc


def _write_run_folder(target: Path, files: dict[str, bytes]) -> int:
    """Write ``files`` into a temporary sibling of ``target`` and rename it into place
    (kpis.json last). Returns the bytes written."""
    ensure_dir(target.parent)
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    ensure_dir(tmp)
    order = sorted(files, key=lambda n: n == "kpis.json")
    for name in order:
        write_bytes(tmp / name, files[name])
    if target.exists():
        shutil.rmtree(target)
    try:
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(target, exc.strerror or str(exc)) from None
    return sum(len(b) for b in files.values())


def clean_partial(out_dir: Path) -> list[Path]:
    """Remove left-over temporary run folders of an interrupted sweep; returns them."""
    removed = []
    for base in (out_dir / RUNS_DIR, out_dir / FAILED_DIR):
        if base.exists():
            for p in base.glob(".*.tmp-*"):
                log.warning("%s: partial run folder of an interrupted sweep; removing it", p)
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def folder_bytes(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


# ---------------------------------------------------------------------------------------------
# executors

def _serial(tasks: list[tuple[RunSpec, str]], c: Campaign) -> Iterator[RunOutput]:
    for spec, text in tasks:
        yield execute_run(text, spec.key, c.keep_mcap, c.plots)


def dask_client(scheduler: str | None, workers: int) -> Any:
    """A Dask client: of the cluster at ``scheduler`` (or DASK_SCHEDULER_ADDRESS), else of a
    LocalCluster of ``workers`` single-threaded worker processes that end with this process."""
    from distributed import Client, LocalCluster

    for name in ("distributed", "distributed.scheduler", "distributed.core"):
        logging.getLogger(name).setLevel(max(logging.getLogger().level, logging.WARNING))
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        log.info("using the Dask cluster at %s", address)
        return Client(address, timeout="30s")
    import warnings
    with warnings.catch_warnings():
        # the scheduler's health endpoint takes another port when 8787 is busy; nothing to act on
        warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               preload=["thermalsim.campaign.lifeline"], silence_logs=logging.WARNING)
    log.info("started a LocalCluster of %d worker processes", workers)
    return Client(cluster)


def _dask(tasks: list[tuple[RunSpec, str]], c: Campaign, client: Any, window: int) -> Iterator[RunOutput]:
    from distributed import as_completed

    pending = iter(tasks)
    ac = as_completed()

    def submit_next() -> bool:
        try:
            spec, text = next(pending)
        except StopIteration:
            return False
        ac.add(client.submit(execute_run, text, spec.key, c.keep_mcap, c.plots, key=f"thermalsim-{spec.key}",
                             pure=False))
        return True

    for _ in range(window):
        if not submit_next():
            break
    for fut in ac:
        try:
            out = fut.result()
        except Exception as exc:  # noqa: BLE001 - a lost worker or a task error: record, go on
            spec_key = str(fut.key).removeprefix("thermalsim-")
            out = RunOutput(spec_key, "", False, reason=f"{type(exc).__name__}: {exc}")
        fut.release()
        yield out
        submit_next()


# ---------------------------------------------------------------------------------------------
# the campaign

@dataclass
class SweepResult:
    table: pd.DataFrame
    n_done_before: int
    n_simulated: int
    failures: dict[str, str]
    redone: list[str]


class SweepLockedError(ValueError):
    """Another sweep is writing into the same campaign folder."""


@contextlib.contextmanager
def sweep_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``<out>/.sweep.lock`` (an exclusive advisory lock the OS releases when the process
    ends, even by kill -9) for as long as a sweep writes into the folder."""
    import fcntl

    path = out_dir / ".sweep.lock"
    fh = open(path, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            raise SweepLockedError(f"{out_dir}: another sweep (pid {holder}) is writing into this folder; "
                                   "wait for it or use another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield
    finally:
        fh.close()


def run_campaign(c: Campaign, out_dir: Path, *, workers: int | None = None, progress: bool = True,
                 limit: int | None = None, scheduler: str | None = None) -> SweepResult:
    """Run every missing simulated run of ``c`` into ``out_dir`` and collect results.csv.

    ``limit`` restricts the sweep to the first N rows of the plan (and the runs they need).
    One sweep at a time per folder (:func:`sweep_lock`).
    """
    out_dir = ensure_dir(out_dir)
    with sweep_lock(out_dir):
        return _run_campaign(c, out_dir, workers=workers, progress=progress, limit=limit, scheduler=scheduler)


def _run_campaign(c: Campaign, out_dir: Path, *, workers: int | None, progress: bool, limit: int | None,
                  scheduler: str | None) -> SweepResult:
    rows_plan = list(c.runs[:limit] if limit else c.runs)
    by_key = {r.key: r for r in c.runs}
    # the simulated runs these rows need (a shared row needs its source), in plan order
    sim_specs = [by_key[k] for k in dict.fromkeys(r.source or r.key for r in rows_plan)]
    clean_partial(out_dir)
    write_text(out_dir / "campaign.json", json.dumps(c.manifest(), indent=2, default=str) + "\n")

    done: dict[str, dict[str, Any]] = {}
    todo: list[tuple[RunSpec, str]] = []
    redone: list[str] = []
    costs: dict[str, dict[str, float]] = _read_costs(out_dir)
    for spec in sim_specs:
        text = c.scenario_text(spec)
        rid = expected_run_id(c, spec)
        run_dir = out_dir / RUNS_DIR / spec.key
        doc = read_done(run_dir, rid)
        if doc is None:
            if run_dir.exists():
                redone.append(spec.key)
            todo.append((spec, text))
        else:
            done[spec.key] = doc
            if spec.key not in costs:
                folder_cost = read_folder_cost(run_dir)
                if folder_cost is not None:
                    costs[spec.key] = folder_cost
    n_before = len(done)
    if n_before:
        log.info("resuming: %d of %d simulated runs already done; %d to run (%d redone)", n_before, len(sim_specs),
                 len(todo), len(redone))
    n_workers = max(1, min(workers or c.workers, max(len(todo), 1)))
    failures: dict[str, str] = {}
    bar = tqdm(total=len(todo), desc=c.name, unit="run", disable=not progress, smoothing=0.1)
    heartbeat = _Heartbeat(c.name, len(todo))
    client = None
    try:
        if not todo:
            outputs: Iterable[RunOutput] = ()
        elif n_workers == 1 and not (scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")):
            outputs = _serial(todo, c)
        else:
            client = dask_client(scheduler, n_workers)
            outputs = _dask(todo, c, client, window=4 * max(n_workers, len(client.scheduler_info()["workers"]) or 1))
        for out in outputs:
            if out.ok:
                if out.cost.get("n_controller_faults") or out.cost.get("n_error_reports"):
                    log.warning("run %s: the controller raised %d time(s) (schedule used instead), %d error "
                                "report(s); see its recording", out.key, out.cost.get("n_controller_faults", 0),
                                out.cost.get("n_error_reports", 0))
                cost_doc = json.dumps(out.cost, indent=1, sort_keys=True) + "\n"
                nbytes = _write_run_folder(out_dir / RUNS_DIR / out.key,
                                           {**out.files, COST_FILE: cost_doc.encode("utf-8")})
                done[out.key] = json.loads(out.files["kpis.json"])
                costs[out.key] = {**out.cost, "disk_bytes": float(nbytes)}
                failures.pop(out.key, None)
            else:
                failures[out.key] = out.reason
                if out.files:
                    _write_run_folder(out_dir / FAILED_DIR / out.key, out.files)
                log.error("run %s failed: %s", out.key, out.reason)
            bar.update(1)
            bar.set_postfix(failed=len(failures), refresh=False)
            if not progress:
                heartbeat.tick(len(failures))
    finally:
        bar.close()
        if client is not None:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
        _write_costs(out_dir, costs)
    table = collect_table(c, rows_plan, done, costs)
    with_failures = out_dir / "failures.json"
    if failures:
        write_text(with_failures, json.dumps(failures, indent=2) + "\n")
        log.error("%d run(s) failed; reasons in %s", len(failures), with_failures)
    elif with_failures.exists():
        with_failures.unlink()
    with atomic_path(out_dir / "results.csv") as tmp:
        table.to_csv(tmp, index=False)
    return SweepResult(table, n_before, len(todo), failures, redone)


class _Heartbeat:
    """Progress for a sweep without a progress bar (in the background): a log line per minute
    with the runs done and an ETA. Wall-clock time is used for these log lines only."""

    def __init__(self, name: str, total: int, every_s: float = 60.0):
        self.name, self.total, self.every_s = name, total, every_s
        self.t0 = self.last = time.monotonic()
        self.done = 0

    def tick(self, n_failed: int) -> None:
        self.done += 1
        now = time.monotonic()
        if now - self.last < self.every_s and self.done < self.total:
            return
        self.last = now
        rate = self.done / max(now - self.t0, 1e-9)
        eta_h = (self.total - self.done) / rate / 3600.0 if rate > 0 else float("nan")
        log.warning("%s: %d of %d runs done (%d failed), %.2f runs/min, ETA %.1f h", self.name, self.done,
                    self.total, n_failed, 60.0 * rate, eta_h)


def _read_costs(out_dir: Path) -> dict[str, dict[str, float]]:
    p = out_dir / "costs.json"
    try:
        doc = json.loads(p.read_text())
        return doc if isinstance(doc, dict) else {}
    except (OSError, json.JSONDecodeError):
        return {}


def read_folder_cost(run_dir: Path) -> dict[str, float] | None:
    """The cost a complete run folder recorded about itself (``cost.json``; ``disk_bytes`` = the
    folder's files now), or None for a folder written before run folders carried their cost."""
    try:
        doc = json.loads((run_dir / COST_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(doc, dict):
        return None
    cost = {k: float(v) for k, v in doc.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    cost["disk_bytes"] = float(sum(p.stat().st_size for p in run_dir.iterdir() if p.is_file()))
    return cost


def _write_costs(out_dir: Path, costs: dict[str, dict[str, float]]) -> None:
    write_text(out_dir / "costs.json", json.dumps(costs, indent=1, sort_keys=True) + "\n")


def collect_table(c: Campaign, rows_plan: list[RunSpec], done: dict[str, dict[str, Any]],
                  costs: dict[str, dict[str, float]]) -> pd.DataFrame:
    """One row per planned run; a shared row carries the KPIs of the run simulated for it and
    names it in ``shared_from``."""
    rows = []
    for spec in rows_plan:
        src = spec.source or spec.key
        doc = done.get(src)
        if doc is None:
            continue
        strat = c.strategies[spec.strategy]
        row: dict[str, Any] = {
            "key": spec.key, "date": spec.date.isoformat(), "strategy": spec.strategy, "controller": strat.controller,
            "spot": strat.spot, "error_pct": spec.error_pct, "pattern": spec.pattern,
            "weather_uncertainty": spec.weather_uncertainty, "shared_from": "" if src == spec.key else src,
            "run_id": doc.get("run_id"),
        }
        cost = costs.get(src, {}) if src == spec.key else {}
        for col in COST_COLUMNS:
            row[col] = cost.get(col, float("nan"))
        row.update({k: (float("nan") if v is None else v) for k, v in doc["kpis"].items()})
        rows.append(row)
    table = pd.DataFrame(rows)
    if not table.empty:
        table = table.sort_values(["date", "strategy", "weather_uncertainty", "error_pct", "pattern"]).reset_index(
            drop=True)
    return table
