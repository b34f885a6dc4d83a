"""What a running job gets: its typed job spec, its directory, its inputs' results, tracking run, logger."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from hilma.compile.graph import Job
from hilma.progress import Progress
from hilma.spec.job import JobSpec
from hilma.store import CHECKPOINT_DIR, ArtifactStore, JobResult
from hilma.tracking import Run


@dataclass
class JobContext:
    job: Job
    dir: Path
    inputs: dict[str, JobResult]  # needed stage name -> that job's result
    run: Run | None
    num_cpus: float = 1.0
    started: float = field(default_factory=time.time)
    artifact_store: ArtifactStore | None = None  # where results are looked up (None: the root of `dir`)

    @property
    def spec(self) -> JobSpec:
        return self.job.spec

    @property
    def stage(self):
        return self.job.spec.stage

    @property
    def seed(self) -> int:
        return self.job.spec.seed

    @property
    def smoke(self) -> bool:
        return self.job.spec.smoke

    @property
    def store(self) -> ArtifactStore:
        """The artifact store inputs are looked up in by hash (with an object store behind it, they are pulled
        to this node)."""
        if self.artifact_store is not None:
            return self.artifact_store
        return ArtifactStore(self.dir.parent.parent)  # job dirs are <root>/jobs/<hash>

    @property
    def checkpoint_dir(self) -> Path:
        d = self.dir / CHECKPOINT_DIR
        d.mkdir(parents=True, exist_ok=True)
        return d

    def log(self, message: str) -> None:
        print(f"[{self.job.name}] {message}", flush=True)

    def progress(self, total: int, unit: str, start: int = 0, what: str = "") -> Progress:
        """A bar for the job's main loop (drawn by the driver when it runs on a terminal; see hilma.progress).
        No lines of its own: the job logs its own lines (`log`) every so often."""
        return Progress(total, f"[{self.job.name}]" + (f" {what}" if what else ""), unit, start=start, lines=False)

    def metrics(self, values: dict[str, float], step: int) -> None:
        if self.run is not None:
            self.run.metrics(values, step)

    def flush_metrics(self) -> None:
        """Send the buffered metrics now: before a checkpoint, so that what it holds is logged too."""
        if self.run is not None:
            self.run.flush()

    def log_evaluation(self, result: dict, identity: dict[str, str], *, suite: str, domain: str,
                       files=()) -> None:
        """An evaluation this job made, as a child run of its run (hilma.tracking.log_evaluation: one run per
        policy and suite, the metric and param names of every evaluation)."""
        if self.run is not None:
            from hilma.tracking import log_evaluation

            self.run.flush()
            log_evaluation(self.run, result, identity, suite=suite, domain=domain, smoke=self.smoke,
                           evaluated_by=f"{self.job.kind} job {self.job.name} @{self.job.hash}", files=files)

    def resumed_at(self, step: int | None, time_s: float | None = None) -> None:
        """Say where the job resumes (the step its checkpoint's metrics reach; None: from scratch), before it logs
        anything: a resumed job's MLflow run then drops what a killed attempt logged past it (Run.resumed_at)."""
        if self.run is not None:
            self.run.resumed_at(step, time_s)
