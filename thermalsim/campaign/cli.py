"""``thermalsim sweep CAMPAIGN.toml``: run a campaign and write its tables and figures."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run an experiment campaign (days x controllers x error levels x patterns)")
    p.add_argument("campaign", help="campaign TOML (see docs/campaigns.md)")
    p.add_argument("--out", help="output folder (default: <output_dir>/<campaign name>)")
    p.add_argument("--workers", type=int, help="parallel worker processes (default: the campaign's)")
    p.add_argument("--limit", type=int, help="run only the first N runs (smoke test)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)

    c = sub.add_parser("claims", help="evaluate the paper's claims (Jain et al. 2018, see docs/campaigns.md) on a winter and a summer campaign")
    c.add_argument("winter", help="results.csv of the winter campaign")
    c.add_argument("summer", help="results.csv of the summer campaign")
    c.add_argument("--out", help="write the Markdown table here")
    c.set_defaults(func=run_claims)


def run(args: argparse.Namespace) -> int:
    from thermalsim.campaign.analysis import perfect_prediction_table, plot_campaign, robustness_table
    from thermalsim.campaign.plan import load_campaign
    from thermalsim.campaign.runner import run_campaign

    c = load_campaign(args.campaign)
    if args.dry_run:
        for spec in c.runs[: args.limit or None]:
            print(spec.key)
        print(f"{len(c.runs)} runs")
        return 0
    out = Path(args.out) if args.out else Path(c.output_dir) / c.name
    table = run_campaign(c, out, workers=args.workers, progress=not args.no_progress, limit=args.limit)
    rob = robustness_table(table) if not table.empty else table
    if not rob.empty:
        rob.to_csv(out / "robustness.csv", index=False)
    perfect = perfect_prediction_table(table) if not table.empty else table
    if not perfect.empty:
        perfect.to_csv(out / "perfect_prediction.csv", index=False)
    figures = plot_campaign(table, rob, out / "figures") if not table.empty else []
    print(f"{len(table)} runs -> {out / 'results.csv'}")
    if not perfect.empty:
        print(perfect.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    if not rob.empty:
        print(rob[["strategy", "error_pct", "n_days", "robust_mean_pct", "robust_std_pct", "inside_pct"]]
              .to_string(index=False, float_format=lambda v: f"{v:.1f}"))
    for f in figures:
        print(f"figure {f}")
    return 1 if (out / "failures.json").exists() else 0


def run_claims(args: argparse.Namespace) -> int:
    import pandas as pd

    from thermalsim.campaign.claims import claims_markdown, evaluate_claims

    md = claims_markdown(evaluate_claims(pd.read_csv(args.winter), pd.read_csv(args.summer)))
    print(md)
    if args.out:
        Path(args.out).write_text(md)
    return 0
