"""Where jobs run: an embedded local Ray (default) or an existing cluster, and the tracking store."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import NonNegInt, PositiveFloat, PositiveInt, Spec
from hilma.spec.limits import MAX_THREADS


class JobResources(Spec):
    num_cpus: PositiveFloat = Field(default=1.0, le=MAX_THREADS)
    num_gpus: float = Field(default=0.0, ge=0, le=64)


class RunnerSpec(Spec):
    """A runner profile (`runners/*.yaml`)."""

    name: str = "local"
    address: str | None = Field(default=None, description="None = start an embedded Ray; else connect here.")
    num_cpus: PositiveInt | None = Field(default=None, le=MAX_THREADS, description="CPUs of the embedded Ray (None = all).")
    tracking_uri: str | None = Field(default=None, description="None = sqlite:///<artifacts>/mlflow.db.")
    max_retries: NonNegInt = Field(default=2, description="Ray retries of a job whose worker died.")
    resources: dict[str, JobResources] = Field(
        default_factory=lambda: {
            "stand": JobResources(num_cpus=1),
            "train_controller": JobResources(num_cpus=2),
            "train_planner": JobResources(num_cpus=2),
            "collect": JobResources(num_cpus=1),
            "motion_dataset": JobResources(num_cpus=1),
            "train_baseline": JobResources(num_cpus=2),
            "evaluate": JobResources(num_cpus=1),
        }
    )
    object_store_memory_mb: PositiveInt = 512
    torch_threads: PositiveInt = Field(
        default=1, le=MAX_THREADS,
        description="Torch intra-op threads per job. 1: the networks are small, MuJoCo has its own thread "
        "pool, and with 2 threads on 2 busy cores a PPO minibatch step was measured 13x slower.",
    )

    def torch_threads_for(self, kind: str) -> int:
        """Torch intra-op threads of a job of `kind`: torch_threads, at most the job's CPUs. Results depend on it (a
        matrix product sums in another order on another thread count), so `hilma eval` uses it too."""
        cpus = self.resources[kind].num_cpus if kind in self.resources else 1.0
        return threads_for(self.torch_threads, cpus)


def threads_for(torch_threads: int, num_cpus: float) -> int:
    return max(1, min(int(torch_threads), int(num_cpus) or 1))
