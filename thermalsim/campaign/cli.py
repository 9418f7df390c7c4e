"""``thermalsim sweep CAMPAIGN.toml`` (run a campaign), ``thermalsim report FOLDER`` (the
reproduction report), ``thermalsim claims`` (the claims table alone)."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger("thermalsim.sweep")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run an experiment campaign (days x strategies x error levels x patterns)",
                       description="Run a campaign (docs/campaigns.md): resumable, crash-safe, on this machine or "
                                   "a Dask cluster. Writes runs/<key>/, results.csv, robustness.csv, "
                                   "perfect_prediction.csv and the report (report/index.html).")
    p.add_argument("campaign", help="campaign TOML (see docs/campaigns.md) or a bundled name (e.g. quick-winter)")
    p.add_argument("--out", help="output folder (default: <output_dir>/<campaign name>)")
    p.add_argument("--workers", type=int, help="local worker processes (default: the campaign's; 1 = this process)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                                       "(default: $DASK_SCHEDULER_ADDRESS, else a LocalCluster on this machine)")
    p.add_argument("--limit", type=int, help="only the first N rows of the plan (smoke test)")
    p.add_argument("--keep-mcap", choices=("all", "failed", "none"), help="which recordings to keep "
                                                                          "(default: the campaign's, 'all')")
    p.add_argument("--plots", action="store_true", help="also write timeseries.csv and plot.png for every run")
    p.add_argument("--dry-run", action="store_true",
                   help="list the plan and check weather and occupancy coverage of every run, then exit")
    p.add_argument("--no-report", action="store_true", help="do not write the HTML report")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (a log line per minute instead)")
    p.set_defaults(func=run)

    r = sub.add_parser("report", help="write the reproduction report (HTML, PNG, CSV) of campaign folder(s)",
                       description="Read one campaign folder, or a folder holding several (e.g. a winter and a "
                                   "summer campaign), and write index.html with its figures and tables.")
    r.add_argument("folder", help="a campaign output folder, or a folder of campaign folders")
    r.add_argument("--out", help="report folder (default: <folder>/report)")
    r.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples over days (default 2000)")
    r.set_defaults(func=run_report)

    a = sub.add_parser("analyse-errors", help="relate a campaign's erroneous patterns to its robustness "
                                              "(CSV + Markdown)",
                       description="For every erroneous run of a campaign folder (or of each campaign folder in "
                                   "it), recompute the predicted and actual occupancy the run had (no simulation: "
                                   "from the runs' scenario.toml, else from the plan campaign.json names) and write, "
                                   "per strategy and error level, the patterns' features (arrival delay, "
                                   "under/over-prediction, first occupied hour, flips, the occupied time no room "
                                   "of a zone is predicted occupied, the data set a prediction was drawn from), "
                                   "their correlation with each run's discomfort increase, the features of every "
                                   "candidate the error window admits and of many joint draws per level, a "
                                   "robustness predicted from the zone feature, and bootstrap intervals of the "
                                   "robustness difference between neighbouring levels (docs/campaigns.md). A sweep "
                                   "still running is read from its finished run folders, read-only.")
    a.add_argument("folder", help="a campaign output folder, or a folder of campaign folders")
    a.add_argument("--out", help="output folder (default: <folder>/error-levels)")
    a.add_argument("--campaign", help="campaign TOML the folder was run from, when its run folders do not keep "
                                      "scenario.toml and campaign.json's source is not on this machine "
                                      "(default: that source, else the bundled campaign of the same name)")
    a.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples (default 2000)")
    a.add_argument("--draws", type=int, default=2000, help="joint draws of the rooms' predictions per date and "
                                                           "level for the offline distribution (default 2000)")
    a.add_argument("--no-progress", action="store_true", help="no progress bar")
    a.set_defaults(func=run_analyse_errors)

    c = sub.add_parser("claims", help="evaluate the paper's claims on a winter and a summer results.csv")
    c.add_argument("winter", help="results.csv of the winter campaign")
    c.add_argument("summer", help="results.csv of the summer campaign")
    c.add_argument("--out", help="write the Markdown table here")
    c.set_defaults(func=run_claims)


def _campaign_path(name: str) -> str:
    from importlib import resources
    p = Path(name)
    if p.exists() or "/" in name or name.endswith(".toml"):
        return name
    return str(resources.files("thermalsim.deploy") / "campaigns" / f"{name}.toml")


def run(args: argparse.Namespace) -> int:
    from thermalsim.campaign.plan import load_campaign
    from thermalsim.exitcodes import ExitCode

    c = load_campaign(_campaign_path(args.campaign))
    if args.keep_mcap:
        c = _replace(c, keep_mcap=args.keep_mcap)
    if args.plots:
        c = _replace(c, plots=True)
    rows = list(c.runs[: args.limit or None])
    sim = [r for r in rows if r.simulated]
    if args.dry_run:
        return _dry_run(c, rows, sim, progress=not args.no_progress)
    from thermalsim.campaign.runner import run_campaign

    out = Path(args.out) if args.out else Path(c.output_dir) / c.name
    log.info("%s: %d rows, %d simulated, %d shared -> %s", c.name, len(rows), len(sim), len(rows) - len(sim), out)
    res = run_campaign(c, out, workers=args.workers, progress=not args.no_progress, limit=args.limit,
                       scheduler=args.scheduler)
    table = res.table
    print(f"{c.name}: {len(table)} rows ({len(sim)} simulated, {len(rows) - len(sim)} shared); "
          f"{res.n_done_before} already done, {res.n_simulated} run now, {len(res.redone)} redone, "
          f"{len(res.failures)} failed -> {out / 'results.csv'}")
    if not table.empty:
        from thermalsim.campaign.analysis import perfect_prediction_table, robustness_table, write_tables
        write_tables(table, out)
        disk = table.loc[table["shared_from"] == "", "disk_bytes"]
        if disk.notna().any():
            print(f"disk: {disk.sum() / 1e6:.1f} MB in runs/, {disk.mean() / 1e6:.2f} MB per simulated run "
                  f"(keep_mcap = {c.keep_mcap})")
        perfect = perfect_prediction_table(table)
        print(perfect.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
        rob = robustness_table(table)
        if not rob.empty:
            print(rob[["strategy", "error_pct", "n_days", "robust_mean_pct", "robust_std_pct", "inside_pct", "shared"]]
                  .to_string(index=False, float_format=lambda v: f"{v:.1f}"))
        if not args.no_report:
            from thermalsim.campaign.report import write_report
            index = write_report([out], out / "report")
            print(f"report {index}")
    if res.failures:
        for key, reason in sorted(res.failures.items())[:10]:
            print(f"FAILED {key}: {reason}", file=sys.stderr)
        return int(ExitCode.FAULT)
    return 0


def _replace(c, **kw):
    from dataclasses import replace
    return replace(c, **kw)


def _dry_run(c, rows, sim, *, progress: bool) -> int:
    from tqdm import tqdm

    from thermalsim.campaign.check import coverage_problems
    from thermalsim.exitcodes import ExitCode

    by_strategy: dict[str, list[int]] = {}
    for r in rows:
        by_strategy.setdefault(r.strategy, [0, 0])[0 if r.simulated else 1] += 1
    print(f"{c.name} ({c.season}, day start: {c.day_start}, keep_mcap: {c.keep_mcap}): {len(rows)} rows, "
          f"{len(sim)} simulated, {len(rows) - len(sim)} shared")
    for name, (n_sim, n_shared) in by_strategy.items():
        s = c.strategies[name]
        why = "" if not n_shared else "  (reads no occupancy forecast: one run per date, shared)"
        print(f"  {name:<18} {s.controller:<17} spot={'on' if s.spot else 'off'}  {n_sim:>5} simulated"
              f"  {n_shared:>5} shared{why}")
    bar = tqdm(total=len(sim), desc="checking coverage", unit="run", disable=not progress)
    problems = coverage_problems(c, sim, progress=bar)
    bar.close()
    for p in problems:
        print(f"NOT COVERED: {p}", file=sys.stderr)
    if problems:
        print(f"{len(problems)} run(s) not covered by the inputs", file=sys.stderr)
        return int(ExitCode.BAD_INPUT)
    print("inputs cover every simulated run (weather hours and occupancy candidates)")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from thermalsim.campaign.report import find_campaigns, write_report

    folder = Path(args.folder)
    campaigns = find_campaigns(folder)
    out = Path(args.out) if args.out else folder / "report"
    index = write_report(campaigns, out, n_boot=args.bootstrap)
    print(f"report {index} ({len(campaigns)} campaign(s): {', '.join(str(p) for p in campaigns)})")
    return 0


def run_analyse_errors(args: argparse.Namespace) -> int:
    from thermalsim.building import ConfigError
    from thermalsim.campaign.errors import ErrorAnalysisError, analyse_folder, find_campaign_folders, \
        markdown_table, write_analysis, LEVEL_COLUMNS
    from thermalsim.exitcodes import ExitCode

    folder = Path(args.folder)
    if args.bootstrap < 100 or args.draws < 1:
        print("error: --bootstrap must be >= 100 and --draws >= 1", file=sys.stderr)
        return int(ExitCode.BAD_INPUT)
    try:
        campaigns = find_campaign_folders(folder)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return int(ExitCode.BAD_INPUT)
    out = Path(args.out) if args.out else folder / "error-levels"
    for camp in campaigns:
        try:
            res = analyse_folder(camp, campaign_file=args.campaign, n_boot=args.bootstrap, n_draws=args.draws,
                                 progress=not args.no_progress)
        except (ErrorAnalysisError, ConfigError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return int(ExitCode.BAD_INPUT)
        written = write_analysis(res, out)
        print(f"{camp}: {len(res.runs)} erroneous runs -> {written['markdown']}")
        print(markdown_table(res.levels, LEVEL_COLUMNS))
    return 0


def run_claims(args: argparse.Namespace) -> int:
    import pandas as pd

    from thermalsim.campaign.claims import claims_markdown, evaluate_claims
    from thermalsim.outputs import write_text

    md = claims_markdown(evaluate_claims(pd.read_csv(args.winter), pd.read_csv(args.summer)))
    print(md)
    if args.out:
        write_text(args.out, md)
    return 0
