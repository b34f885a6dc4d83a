"""Where jobs run: an embedded local Ray (default) or an existing cluster, and the tracking store."""

from __future__ import annotations

import re

from pydantic import Field, field_validator

from hilma.spec.base import NonNegInt, PositiveFloat, PositiveInt, Spec
from hilma.spec.limits import MAX_THREADS

S3_SCHEME = "s3://"
_BUCKET = re.compile(r"^[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]$")  # S3's bucket naming rules (the common subset)


class JobResources(Spec):
    num_cpus: PositiveFloat = Field(default=1.0, le=MAX_THREADS)
    num_gpus: float = Field(default=0.0, ge=0, le=64)
    prefer: str | None = Field(
        default=None, min_length=1, max_length=100,
        description="A custom Ray resource (`ray start --resources '{\"NAME\": 1}'`): jobs of this kind go to a "
        "live node that offers it, and to any other node when none does (node affinity, soft).")


class ArtifactStoreSpec(Spec):
    """Where job folders (results, checkpoints, leases) live when they are not the run's `--artifacts` folder.

    `url: s3://BUCKET/PREFIX`: an S3-compatible object store (AWS, MinIO, moto), credentials from the environment
    (AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY, AWS_PROFILE, an instance role): never in a profile. Each job works
    in a node-local staging folder and syncs with the store (hilma/mirror.py). `url: /PATH`: a shared filesystem
    every node mounts at that path; jobs write there directly."""

    url: str = Field(min_length=1, max_length=1000)
    endpoint_url: str | None = Field(default=None, max_length=1000,
                                     description="An S3-compatible server (http://127.0.0.1:9000); None = AWS.")
    region: str | None = Field(default=None, max_length=64, description="None = the environment's, else us-east-1.")
    staging: str | None = Field(default=None, max_length=1000,
                                description="Node-local folder jobs work in (None = <temp dir>/hilma-staging).")

    @field_validator("url")
    @classmethod
    def _url(cls, url: str) -> str:
        if url.startswith(S3_SCHEME):
            bucket = url[len(S3_SCHEME):].split("/", 1)[0]
            if not _BUCKET.match(bucket):
                raise ValueError(f"{url!r}: the bucket name {bucket!r} is not a valid S3 bucket name (3-63 "
                                 "lower-case letters, digits, dots and hyphens)")
            return url.rstrip("/")
        if "://" in url:
            raise ValueError(f"{url!r}: an artifact store is s3://BUCKET/PREFIX or a shared folder's path")
        return url

    @field_validator("endpoint_url")
    @classmethod
    def _endpoint(cls, url: str | None) -> str | None:
        if url is not None and not url.startswith(("http://", "https://")):
            raise ValueError(f"{url!r}: an endpoint is http://HOST:PORT or https://HOST:PORT")
        return url

    @property
    def is_object_store(self) -> bool:
        return self.url.startswith(S3_SCHEME)

    @property
    def bucket(self) -> str:
        return self.url[len(S3_SCHEME):].split("/", 1)[0]

    @property
    def prefix(self) -> str:
        """The key prefix under the bucket, "" or ending in "/"."""
        rest = self.url[len(S3_SCHEME):].split("/", 1)
        return (rest[1].strip("/") + "/") if len(rest) > 1 and rest[1].strip("/") else ""


class RunnerSpec(Spec):
    """A runner profile (`runners/*.yaml`)."""

    name: str = "local"
    address: str | None = Field(default=None, description="None = start an embedded Ray; else connect here.")
    num_cpus: PositiveInt | None = Field(default=None, le=MAX_THREADS, description="CPUs of the embedded Ray (None = all).")
    tracking_uri: str | None = Field(default=None, description="None = sqlite:///<artifacts>/mlflow.db; an MLflow "
                                     "server: http://HOST:PORT.")
    artifact_store: ArtifactStoreSpec | None = Field(
        default=None, description="None = job folders under the run's --artifacts folder.")
    max_retries: NonNegInt = Field(default=2, description="Ray retries of a job whose worker died.")
    resources: dict[str, JobResources] = Field(
        default_factory=lambda: {
            "stand": JobResources(num_cpus=1),
            "train_controller": JobResources(num_cpus=2),
            "train_planner": JobResources(num_cpus=2),
            "collect": JobResources(num_cpus=2),  # its target domain steps its envs on sim.threads (2) threads
            "motion_dataset": JobResources(num_cpus=1),
            "train_baseline": JobResources(num_cpus=2),
            "evaluate": JobResources(num_cpus=2),  # the suites step their envs on sim.threads (2) threads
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
