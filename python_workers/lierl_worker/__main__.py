"""Command line: ``python -m lierl_worker run --job JOB.json`` (exit 0 done, 2 bad job, 1 crash)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lierl_worker", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run_parser = sub.add_parser("run", help="train one job and write its metrics next to the job file")
    run_parser.add_argument("--job", required=True, help="path to the job file (job.json)")
    check_parser = sub.add_parser("check", help="validate a job file and exit")
    check_parser.add_argument("--job", required=True)
    args = parser.parse_args(argv)

    from lierl_worker import job as job_module

    try:
        job = job_module.load(args.job)
        if args.command == "check":
            return 0
        from lierl_worker import train

        train.run(job)
    except job_module.JobError as err:
        print(f"lierl-worker: bad job file {args.job}: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
