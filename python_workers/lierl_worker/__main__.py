"""Command line: ``python -m lierl_worker run --job JOB.json`` (exit 0 done, 2 bad job, 1 crash);
``python -m lierl_worker eval --job JOB.json [--policy final] [--episodes N] [--seed S]`` re-evaluates a
finished job's saved policy and prints its metrics as one JSON line."""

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
    eval_parser = sub.add_parser("eval", help="re-evaluate a finished job's saved policy; print its metrics (JSON)")
    eval_parser.add_argument("--job", required=True)
    eval_parser.add_argument("--policy", default="final", help="final (default) or step-<env steps>")
    eval_parser.add_argument("--episodes", type=int, help="default: the job's eval.episodes")
    eval_parser.add_argument("--seed", type=int, help="default: the seed of that policy's evaluation in the run")
    args = parser.parse_args(argv)

    from lierl_worker import job as job_module
    from lierl_worker.contract import EXIT_BAD_JOB, EXIT_DONE

    try:
        job = job_module.load(args.job)
        if args.command == "check":
            return EXIT_DONE
        if args.command == "eval":
            import json

            from lierl_worker import policy

            if args.episodes is not None and args.episodes < 1:
                raise job_module.JobError(f"--episodes {args.episodes}: at least 1")
            if args.seed is not None and not 0 <= args.seed < 2**32:
                raise job_module.JobError(f"--seed {args.seed}: 0 to 2^32 - 1 (numpy's seeds)")
            print(json.dumps(policy.evaluate_saved(job, args.policy, args.episodes, args.seed)), flush=True)
            return EXIT_DONE
        from lierl_worker import train

        train.run(job)
    except job_module.JobError as err:
        what = "cannot evaluate" if args.command == "eval" else "bad job file"
        print(f"lierl-worker: {what} {args.job}: {err}", file=sys.stderr)
        return EXIT_BAD_JOB
    return EXIT_DONE


if __name__ == "__main__":
    sys.exit(main())
