"""The spec language: typed, frozen pydantic models with the paper's values as defaults."""

from hilma.spec.experiment import Experiment, Stage
from hilma.spec.runner import RunnerSpec
from hilma.spec.suite import Suite

__all__ = ["Experiment", "RunnerSpec", "Stage", "Suite"]
