"""The critic's squared TD errors over each checkpoint's own replay buffer (`td_errors.py` here).

    python studies/critic_td/critic_td.py RUN_DIR [RUN_DIR ...] [--steps 3001600 4000000] [--md out.md] [--json out.json]

RUN_DIR is a run directory (one seed's: `<run>` or `<run>/seed_<k>`). Every checkpoint in it that
kept its replay buffer gets a row (or only `--steps`): the buffer's mean squared TD error (the
critic loss the minibatches estimate), its median and tail, how much of it the 0.01/0.1/1% of rows
with the largest errors carry, how many of those rows end in a fall, and the ranges of Q and of the
target beside the range no discounted return of the stored rewards can leave. Analysis only: no
timing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Optional, Sequence

from td_errors import TOP_SHARES, TDReport, td_report  # this folder's (a script's folder is on sys.path)

from bipedjax.runs.checkpoint import replay_steps

HEADER = ("| run | step | rows | mean (Q − y)² | median | 99.9th pct | max | "
          + " | ".join(f"top {f:.2%} of rows carry" for f in TOP_SHARES)
          + " | falls in the top 0.1% (all rows) | Q range | y range | return bound"
          + " | max input, top 0.1% (others) | twin gap, top 0.1% (others) |")


def row(run: str, r: TDReport) -> str:
    lo, hi = r.return_bound
    shares = " | ".join(f"{r.top_share[f]:.1%}" for f in TOP_SHARES)
    return (f"| {run} | {r.step:,} | {r.rows:,} | {r.mean:.3g} | {r.median:.3g} | {r.p999:.3g} | {r.max:.3g} | "
            f"{shares} | {r.top_done_share:.1%} ({r.done_share:.2%}) | {r.q_range[0]:.4g} … {r.q_range[1]:.4g} | "
            f"{r.target_range[0]:.4g} … {r.target_range[1]:.4g} | {lo:.4g} … {hi:.4g} | "
            f"{r.input_extent[0]:.3g} ({r.input_extent[1]:.3g}) | {r.critic_gap[0]:.3g} ({r.critic_gap[1]:.3g}) |")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (one seed's each)")
    parser.add_argument("--steps", nargs="*", type=int, default=None, help="only these checkpoints")
    parser.add_argument("--md", type=Path, default=None, help="write the table here too")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)
    lines, records = [HEADER, "|" + "---|" * (HEADER.count("|") - 1)], []
    print(lines[0]), print(lines[1])
    for run_dir in args.runs:
        steps = replay_steps(run_dir) if args.steps is None else args.steps
        if not steps:
            raise SystemExit(f"{run_dir}: no checkpoint with its replay buffer (train with --save-replay)")
        for step in steps:
            report = td_report(run_dir, step)
            lines.append(row(str(run_dir), report))
            print(lines[-1], flush=True)
            records.append({"run": str(run_dir), **report._asdict(), "return_bound": report.return_bound,
                            "top_share": {str(k): v for k, v in report.top_share.items()}})
    if args.md:
        args.md.write_text("\n".join(lines) + "\n")
    if args.json:
        args.json.write_text(json.dumps(records, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
