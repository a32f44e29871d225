"""The worker contract, as lierl states it (src/contract.rs, the owner; written into job_schema.json's
``contract`` by ``lierl schema``): the files a worker writes into its job's directory, their columns in
order, and its exit codes. The worker's writers take every column name and exit code from here."""

from __future__ import annotations

import json
from pathlib import Path

_CONTRACT = json.loads(Path(__file__).with_name("job_schema.json").read_text())["contract"]

FILES: dict[str, str] = dict(_CONTRACT["files"])
EVAL_COLUMNS: list[str] = list(_CONTRACT["columns"][FILES["eval"]])
SUMMARY_COLUMNS: list[str] = list(_CONTRACT["columns"][FILES["summary"]])
TRAIN_COLUMNS: list[str] = list(_CONTRACT["columns"][FILES["train"]])
DIAGNOSTICS: tuple[str, ...] = tuple(_CONTRACT["diagnostics"])
METRICS_SCHEMA_VERSION: int = _CONTRACT["metrics_schema_version"]
EXIT_DONE: int = _CONTRACT["exit"]["done"]
EXIT_BAD_JOB: int = _CONTRACT["exit"]["bad_job"]
# Stopped on request after a checkpoint (EX_TEMPFAIL): run the job again to continue.
EXIT_INTERRUPTED: int = _CONTRACT["exit"]["interrupted"]
# Per task, the network sizes lierl's estimates count and whether it has a scripted expert (checked
# against the envs by tests/test_contract.py).
TASKS: dict[str, dict] = dict(_CONTRACT["tasks"])
