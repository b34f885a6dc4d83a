"""The compiled job DAG: each job with its kind, inputs (needs), own sub-spec, hash and env/learner graphs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hilma.spec.job import JobSpec
from hilma.spec.sweep import format_value


@dataclass(frozen=True)
class EnvGraph:
    """What the MuJoCo world of a job holds, which wrappers act on it, and its spaces."""

    world: tuple[str, ...]
    wrappers: tuple[str, ...]
    observation: dict[str, dict[str, Any]]  # group -> {"size": n, "blocks": [[name, n], ...]}
    action: dict[str, Any]  # {"size": n, "blocks": [...], "low": [...], "high": [...]} (low/high optional)
    physics: dict[str, Any]

    def describe(self) -> list[str]:
        lines = [f"world: {', '.join(self.world)}", f"wrappers: {' -> '.join(self.wrappers) or 'none'}"]
        for group, space in self.observation.items():
            blocks = ", ".join(f"{n}:{k}" for n, k in space["blocks"])
            lines.append(f"obs[{group}] ({space['size']}): {blocks}")
        blocks = ", ".join(f"{n}:{k}" for n, k in self.action["blocks"])
        lines.append(f"action ({self.action['size']}): {blocks}")
        lines.append("physics: " + ", ".join(f"{k}={v}" for k, v in self.physics.items()))
        return lines


@dataclass(frozen=True)
class LearnerGraph:
    """Networks (with layer sizes) and the algorithm of a job."""

    algorithm: str
    # name -> {"layers": [in, h1, ..., out], "activations": [...]}, or {"layers": [], "params": N, "shows": line}
    networks: dict[str, dict[str, Any]]
    hyperparameters: dict[str, Any]

    def describe(self) -> list[str]:
        hp = self.hyperparameters
        extra = ["mirror augmentation"] if hp.get("mirror_augmentation") else []
        if hp.get("symmetry"):
            sym = hp["symmetry"]
            parts = (["data augmentation"] if sym.get("data_augmentation") else []) + (
                [f"mirror loss {sym['mirror_loss_coef']}"] if sym.get("mirror_loss_coef") else [])
            extra.append(f"symmetry: {', '.join(parts)}")
        lines = [f"algorithm: {self.algorithm}" + (f" ({'; '.join(extra)})" if extra else "")]
        for name, net in self.networks.items():
            if "shows" in net:  # not an MLP: its own line (the depth encoder)
                lines.append(f"{name}: {net['shows']}")
                continue
            acts = net.get("activations")
            lines.append(f"{name}: {' -> '.join(map(str, net['layers']))}" + (f" ({', '.join(acts)})" if acts else ""))
        return lines


@dataclass(frozen=True)
class Job:
    name: str
    kind: str
    needs: tuple[str, ...]
    spec: JobSpec  # the job's resolved sub-spec (what its hash covers)
    hash: str
    env: EnvGraph | None = None
    learner: LearnerGraph | None = None
    # In a sweep: the labels of the points that share this job, and the (axis label, value) pairs that make
    # it differ from the stage's other jobs (its name's suffix). Both empty outside a sweep.
    points: tuple[str, ...] = ()
    variant: tuple[tuple[str, Any], ...] = ()

    @property
    def stage_name(self) -> str:
        """The stage this job runs: its name without a sweep point's `[...]` (stage names have no `[`)."""
        return self.name.split("[", 1)[0]

    @property
    def input_names(self) -> tuple[str, ...]:
        """The needed jobs as the stage names them (its job body's `ctx.inputs` keys), in `needs` order."""
        return tuple(self.spec.inputs)

    @property
    def key(self) -> str:
        """Directory name of this job's artifacts."""
        return f"{self.name}-{self.hash}"


@dataclass(frozen=True)
class SweepInfo:
    """A sweep's axes (field path, label, values), its points' labels in grid order, the labels of its seed
    axes (aggregated over) and, where one applies, a one-line note on what the sweep shares."""

    axes: tuple[tuple[str, str, tuple[Any, ...]], ...]
    points: tuple[str, ...]
    seed_axes: tuple[str, ...] = ()
    note: str = ""
    point_values: tuple[tuple[tuple[str, Any], ...], ...] = ()  # per point: (axis label, value), axis order

    def sharing(self, job: "Job") -> str:
        n = len(self.points)
        if len(job.points) == n:
            return "shared by both points" if n == 2 else f"shared by all {n} points" if n > 1 else "the one point"
        if len(job.points) == 1:
            return f"point {job.points[0]}"
        return f"shared by {len(job.points)} of {n} points: {'; '.join(job.points)}"


@dataclass(frozen=True)
class JobGraph:
    experiment: str
    hash: str
    smoke: bool
    jobs: tuple[Job, ...]
    resolved: dict[str, Any] = field(repr=False, default_factory=dict)
    sweep: SweepInfo | None = None  # set when the graph is a sweep's grid (hilma/compile/sweep.py)

    def job(self, name: str) -> Job:
        for j in self.jobs:
            if j.name == name:
                return j
        raise KeyError(name)

    def topological(self) -> list[Job]:
        """Jobs in dependency order (the compiler already emits them so; this checks it)."""
        done: set[str] = set()
        order = []
        for j in self.jobs:
            missing = [n for n in j.needs if n not in done]
            if missing:
                raise ValueError(f"job {j.name} needs {missing} which come later")
            order.append(j)
            done.add(j.name)
        return order

    def to_json(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "hash": self.hash,
            "smoke": self.smoke,
            "jobs": [{"name": j.name, "kind": j.kind, "needs": list(j.needs), "hash": j.hash} for j in self.jobs],
            "graphs": {
                j.name: {
                    "env": None if j.env is None else {
                        "world": list(j.env.world), "wrappers": list(j.env.wrappers),
                        "observation": j.env.observation, "action": j.env.action, "physics": j.env.physics,
                    },
                    "learner": None if j.learner is None else {
                        "algorithm": j.learner.algorithm, "networks": j.learner.networks,
                        "hyperparameters": j.learner.hyperparameters,
                    },
                }
                for j in self.jobs
            },
            "resolved": self.resolved,
            **({} if self.sweep is None else {"sweep": {
                "axes": [{"path": p, "label": lab, "values": list(v)} for p, lab, v in self.sweep.axes],
                "points": list(self.sweep.points), "seed_axes": list(self.sweep.seed_axes), "note": self.sweep.note,
                "jobs": {j.name: {"stage": j.stage_name, "points": list(j.points), "variant": dict(j.variant)}
                         for j in self.jobs}}}),
        }

    def describe(self) -> str:
        lines = [f"experiment {self.experiment}  hash {self.hash}{'  (smoke)' if self.smoke else ''}"]
        if self.sweep is not None:
            axes = " x ".join(f"{p}=[{', '.join(map(format_value, v))}]" for p, _, v in self.sweep.axes)
            lines.append(f"sweep: {len(self.sweep.points)} points over {axes}; {len(self.jobs)} jobs")
            if self.sweep.note:
                lines.append(self.sweep.note)
        for j in self.jobs:
            needs = f"  <- {', '.join(j.needs)}" if j.needs else ""
            shared = f"  ({self.sweep.sharing(j)})" if self.sweep is not None else ""
            lines.append(f"\n[{j.name}] {j.kind}  hash {j.hash}{needs}{shared}")
            for part in (j.env, j.learner):
                if part is not None:
                    lines += [f"    {line}" for line in part.describe()]
        return "\n".join(lines)
