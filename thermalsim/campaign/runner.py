"""Run a campaign: every run in-process (identical to a multi-process run, tested), in a pool
of spawned worker processes; results are resumable (a run whose kpis.json exists is skipped)
and collected into one table (results.csv) plus robustness and figures (analysis.py)."""
from __future__ import annotations

import json
import logging
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

from thermalsim.campaign.plan import Campaign, RunSpec

log = logging.getLogger(__name__)


def _run_one(text: str, key: str, run_dir: str) -> dict[str, Any]:
    """Worker: simulate one scenario in-process, analyse its recording, return the row."""
    from thermalsim.analysis import report
    from thermalsim.recording.reader import load_run
    from thermalsim.runtime.inprocess import run_inprocess
    from thermalsim.scenario import scenario_from_text

    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario_path = out / "scenario.toml"
    scenario_path.write_text(text)
    sc = scenario_from_text(text, scenario_path)
    mcap = run_inprocess(sc, out / "run.mcap", progress=False)
    kpis = report(load_run(mcap), out)
    return {"key": key, "run_id": sc.run_id, "mcap": str(mcap), **kpis}


def run_campaign(c: Campaign, out_dir: Path, *, workers: int | None = None, progress: bool = True,
                 limit: int | None = None) -> pd.DataFrame:
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = list(c.runs[:limit] if limit else c.runs)
    rows: list[dict[str, Any]] = []
    todo: list[RunSpec] = []
    for spec in runs:
        kj = out_dir / spec.key / "kpis.json"
        if kj.exists():
            doc = json.loads(kj.read_text())
            rows.append({"key": spec.key, "run_id": doc.get("run_id"), "mcap": str(out_dir / spec.key / "run.mcap"),
                         **{k: (float("nan") if v is None else v) for k, v in doc["kpis"].items()}})
        else:
            todo.append(spec)
    if len(todo) < len(runs):
        log.info("resuming: %d of %d runs already done", len(runs) - len(todo), len(runs))
    n_workers = min(workers or c.workers, max(len(todo), 1))
    failures: list[tuple[str, str]] = []
    bar = tqdm(total=len(todo), desc=c.name, unit="run", disable=not progress)
    if n_workers == 1:
        for spec in todo:
            try:
                rows.append(_run_one(c.scenario_text(spec), spec.key, str(out_dir / spec.key)))
            except Exception as exc:  # one bad run must not lose the others
                failures.append((spec.key, f"{type(exc).__name__}: {exc}"))
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(_run_one, c.scenario_text(s), s.key, str(out_dir / s.key)): s for s in todo}
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    rows.append(fut.result())
                except Exception as exc:
                    failures.append((spec.key, f"{type(exc).__name__}: {exc}"))
                bar.update(1)
    bar.close()
    by_key = {s.key: s for s in runs}
    table = pd.DataFrame(rows)
    if not table.empty:
        table.insert(1, "date", [by_key[k].date.isoformat() for k in table["key"]])
        table.insert(2, "controller", [by_key[k].controller for k in table["key"]])
        table.insert(3, "spot", [by_key[k].spot for k in table["key"]])
        table.insert(4, "error_pct", [by_key[k].error_pct for k in table["key"]])
        table.insert(5, "pattern", [by_key[k].pattern for k in table["key"]])
        table = table.sort_values(["date", "controller", "spot", "error_pct", "pattern"]).reset_index(drop=True)
    table.to_csv(out_dir / "results.csv", index=False)
    if failures:
        (out_dir / "failures.json").write_text(json.dumps(failures, indent=2))
        log.error("%d run(s) failed; see %s", len(failures), out_dir / "failures.json")
    return table
