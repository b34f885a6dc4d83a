"""Spec -> JobGraph, EnvGraph, LearnerGraph: pure, fast, printable."""

from hilma.compile.compiler import compile_experiment
from hilma.spec.experiment import referenced_suites
from hilma.compile.graph import EnvGraph, Job, JobGraph, LearnerGraph

__all__ = ["EnvGraph", "Job", "JobGraph", "LearnerGraph", "compile_experiment", "referenced_suites"]
