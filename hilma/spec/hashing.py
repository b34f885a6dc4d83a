"""The one place that hashes specs: canonical JSON, job hashes (with each job kind's code version), lineages."""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

if TYPE_CHECKING:
    from hilma.spec.job import JobSpec

# The meaning of every job's outputs for the same spec (bump: every cache entry is invalidated).
CODE_SCHEMA = 1

# Per job kind: bump when that kind's code computes other numbers for the same spec (physics stepping, a
# metric, a reward), so the cache never serves numbers the current code would not produce. Version 1 is the
# code the shipped artifacts were made with and is left out of the hash, so their hashes stand.
CODE_VERSIONS: dict[str, int] = {
    "stand": 1,
    "train_controller": 1,
    "train_planner": 1,
    "collect": 1,
    "motion_dataset": 1,
    "train_baseline": 1,
    # 2: NavLoad attempts run until the load rests (or the timeout); success at every radius. 3: each NavLoad
    # attempt draws its load position noise from a stream of its own (hilma.envs.load_noise).
    "evaluate": 3,
}

# An evaluation protocol's own code version, per suite kind, where it is above 1: an evaluate job over such suites
# carries these (JobSpec.protocol_versions), so changing one task's evaluation leaves the other tasks' evaluate
# hashes (and caches) as they are. 2: each episode (Dribble) or trial (StepOStone) draws its random numbers from
# streams of its own (hilma.envs.streams). 3 (Dribble): the robot's heading error from the command is reported.
# 4 (Dribble): the robot's walk offset from its heading is reported.
PROTOCOL_VERSIONS: dict[str, int] = {
    "dribble_tracking": 4,
    "dribble_uturn": 4,
    "stepostone": 2,
}

# Budget fields that only say how long to train: PPO jobs (controllers, PPO planners) that differ only in these
# form one lineage, and a job continues the furthest checkpoint of its lineage instead of starting over ("extend the
# budget").
DURATION_FIELDS = ("iterations", "max_wall_s", "checkpoint_every")


def canonical_json(obj: Any) -> str:
    if isinstance(obj, BaseModel):
        obj = obj.model_dump(mode="json", by_alias=True)
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def spec_hash(obj: Any, length: int = 12) -> str:
    """sha256 of the canonical JSON of a resolved spec (defaults filled in, except options whose off value is
    left out so that older specs keep their hashes; keys sorted)."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:length]


def job_hash(spec: "JobSpec") -> str:
    return spec_hash(spec)


def graph_hash(job_hashes: dict[str, str], smoke: bool) -> str:
    return spec_hash({"jobs": job_hashes, "smoke": smoke})


def lineage_hash(spec: "JobSpec") -> str:
    """The hash of a PPO job (a controller's, a PPO planner's) with its duration fields, evaluation suite and
    suites left out."""
    stage = spec.stage
    budget = stage.budget.model_dump(mode="json", exclude=set(DURATION_FIELDS))
    stage_dump = stage.model_dump(mode="json", exclude={"budget", "eval_suite"})
    dump = spec.model_dump(mode="json", by_alias=True, exclude={"suites", "stage"})
    return spec_hash({**dump, "stage": {**stage_dump, "budget": budget}})
