"""What a running job gets: its typed stage and shared specs, its directory, inputs, tracking run, logger."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter

from hilma.compile.graph import Job
from hilma.run.store import CHECKPOINT_DIR, ArtifactStore
from hilma.tracking import Run
from hilma.spec.experiment import Stage
from hilma.spec.gait import GaitSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import Suite

_STAGE = TypeAdapter(Stage)
_SUITE = TypeAdapter(Suite)


@dataclass
class JobContext:
    job: Job
    dir: Path
    inputs: dict[str, dict[str, Any]]  # needed job name -> its result (with "dir")
    run: Run | None
    num_cpus: float = 1.0
    started: float = field(default_factory=time.time)

    @property
    def stage(self):
        return _STAGE.validate_python(self.job.spec["stage"])

    @property
    def robot(self) -> RobotSpec:
        return RobotSpec.model_validate(self.job.spec["robot"])

    @property
    def sim(self) -> SimSpec:
        return SimSpec.model_validate(self.job.spec["sim"])

    @property
    def gait(self) -> GaitSpec:
        return GaitSpec.model_validate(self.job.spec["gait"])

    @property
    def residual(self) -> ResidualSpec:
        return ResidualSpec.model_validate(self.job.spec["residual"])

    @property
    def seed(self) -> int:
        return int(self.job.spec["seed"])

    @property
    def smoke(self) -> bool:
        return bool(self.job.spec["smoke"])

    def suite(self, name: str) -> Suite:
        return _SUITE.validate_python(self.job.spec["suites"][name])

    @property
    def store(self) -> ArtifactStore:
        return ArtifactStore(self.dir.parent.parent)  # job dirs are <root>/jobs/<hash>

    @property
    def checkpoint_dir(self) -> Path:
        d = self.dir / CHECKPOINT_DIR
        d.mkdir(parents=True, exist_ok=True)
        return d

    def log(self, message: str) -> None:
        print(f"[{self.job.name}] {message}", flush=True)

    def metrics(self, values: dict[str, float], step: int) -> None:
        if self.run is not None:
            self.run.metrics(values, step)
