"""Policy references (pretrained:NAME, a job dir, a checkpoint) -> job dir, spec, and a weights-only torch actor."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from pydantic import TypeAdapter, ValidationError
from tensordict import TensorDict

from hilma.compile import spaces
from hilma.errors import HilmaUserError
from hilma.run.store import CHECKPOINT_DIR, RESULT_FILE, pretrained_dir
from hilma.storage import load_checkpoint, read_json
from hilma.spec.experiment import ControllerStage
from hilma.spec.robot import RobotSpec

PRETRAINED_PREFIX = "pretrained:"
SPEC_FILE = "spec.json"
POLICY_DIR = "policy"
ACTOR_FILE = "actor.pt"
_CONTROLLER_STAGE = TypeAdapter(ControllerStage)
_SPEC_KEYS = ("stage", "robot", "sim", "gait", "residual", "seed")


@dataclass(frozen=True)
class ResolvedPolicy:
    """Where a REF points: its job directory, the job's resolved sub-spec, and the file holding the weights."""

    ref: str
    job_dir: Path
    spec: dict[str, Any]
    weights: Path  # policy/actor.pt, or the checkpoint the REF named (both hold "actor_state_dict")


def _job_dir_for(ref: str, artifacts: Path | None) -> tuple[Path, Path | None]:
    """(job dir, checkpoint file or None) for a REF, or a one-line HilmaUserError."""
    if ref.startswith(PRETRAINED_PREFIX):
        return pretrained_dir(ref[len(PRETRAINED_PREFIX):]), None
    path = Path(ref).expanduser()
    if not path.exists() and artifacts is not None and (Path(artifacts) / "jobs" / ref).is_dir():
        path = Path(artifacts) / "jobs" / ref  # a bare job hash
    if not path.exists():
        raise HilmaUserError(f"{ref}: no such policy (expected pretrained:NAME, a job directory, "
                             f"a job hash under {artifacts}/jobs, or a checkpoint file)")
    if path.is_file():
        if path.parent.name != CHECKPOINT_DIR:
            raise HilmaUserError(f"{ref}: a checkpoint file must lie in a job directory's {CHECKPOINT_DIR}/ folder")
        return path.parent.parent, path
    if path.name == POLICY_DIR and (path.parent / SPEC_FILE).exists():
        path = path.parent  # <job>/policy given: the job is one level up
    return path, None


def resolve_policy_ref(ref: str, artifacts: Path | None = None) -> ResolvedPolicy:
    """Resolve a --policy REF to a controller job. Every failure is a one-line HilmaUserError naming the REF."""
    job_dir, checkpoint = _job_dir_for(ref, artifacts)
    spec = read_json(job_dir / SPEC_FILE)
    if not isinstance(spec, dict):
        has_result = (job_dir / RESULT_FILE).exists()
        raise HilmaUserError(f"{ref}: {job_dir} is not a job directory ({SPEC_FILE} "
                             f"{'unreadable' if (job_dir / SPEC_FILE).exists() else 'missing'}"
                             f"{'' if has_result else f', no {RESULT_FILE}'})")
    missing = [k for k in _SPEC_KEYS if k not in spec]
    if missing:
        raise HilmaUserError(f"{ref}: {job_dir / SPEC_FILE} lacks {', '.join(missing)} (not a hilma job spec)")
    kind = spec.get("kind", spec["stage"].get("kind") if isinstance(spec["stage"], dict) else None)
    if kind != "train_controller":
        raise HilmaUserError(f"{ref}: job kind {kind!r} is not a controller (train_controller) job")
    if checkpoint is None:
        weights = job_dir / POLICY_DIR / ACTOR_FILE
        if not weights.exists():
            ckpts = sorted((job_dir / CHECKPOINT_DIR).glob("*.pt")) if (job_dir / CHECKPOINT_DIR).is_dir() else []
            hint = f"; pass a checkpoint instead: {ckpts[-1]}" if ckpts else ""
            raise HilmaUserError(f"{ref}: no exported policy ({POLICY_DIR}/{ACTOR_FILE} missing; "
                                 f"training unfinished?){hint}")
    else:
        weights = checkpoint
    return ResolvedPolicy(ref=ref, job_dir=job_dir.resolve(), spec=spec, weights=weights.resolve())


def controller_stage(spec: dict[str, Any], ref: str = "policy") -> ControllerStage:
    try:
        return _CONTROLLER_STAGE.validate_python(spec["stage"])
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise HilmaUserError(f"{ref}: spec.json stage.{where}: {first['msg']}") from None


def build_actor(spec: dict[str, Any], ref: str = "policy"):
    """An untrained rsl-rl MLPModel with exactly the architecture training built (hilma.learn.ppo.train_config)."""
    from rsl_rl.utils import resolve_class

    from hilma.learn.ppo import train_config

    stage = controller_stage(spec, ref)
    robot = RobotSpec.model_validate(spec["robot"])
    obs_dim = spaces.controller_actor_layout(robot, stage.observation).size
    cfg = train_config(stage.algorithm, 1, stage.observation.privileged_critic)
    actor_class, actor_cfg = resolve_class(cfg["actor"])
    dummy = TensorDict({"policy": torch.zeros(1, obs_dim)}, batch_size=[1])
    return actor_class(dummy, {"actor": ["policy"]}, "actor", len(robot.joint_names), **actor_cfg)


class ControllerPolicy:
    """Deterministic inference: obs (TensorDict with group "policy", or an (N, obs_dim) tensor) -> actions."""

    def __init__(self, actor, name: str, job_dir: Path | None = None):
        self.actor = actor.to("cpu").eval()
        self.name = name
        self.job_dir = job_dir
        self.obs_dim = actor.obs_dim

    def __call__(self, obs) -> torch.Tensor:
        if isinstance(obs, torch.Tensor):
            obs = TensorDict({"policy": obs.float()}, batch_size=[obs.shape[0]])
        with torch.inference_mode():
            return self.actor(obs)  # MLPModel: deterministic output (distribution mean) by default


def load_actor(spec: dict[str, Any], weights: Path, ref: str = "policy"):
    """Rebuild the actor and load its state dict with torch.load(weights_only=True); never TorchScript."""
    actor = build_actor(spec, ref)
    try:
        state = load_checkpoint(weights)
    except HilmaUserError as exc:
        raise HilmaUserError(f"{ref}: {exc.lines[0]}") from None
    if not isinstance(state, dict) or "actor_state_dict" not in state:
        raise HilmaUserError(f"{ref}: {weights} holds no actor_state_dict")
    try:
        actor.load_state_dict(state["actor_state_dict"], strict=True)
    except RuntimeError as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HilmaUserError(f"{ref}: weights in {weights.name} do not fit the network in spec.json ({detail})") \
            from None
    return actor.eval()


def load_policy(ref: str | ResolvedPolicy, artifacts: Path | None = None) -> tuple[ControllerPolicy, ResolvedPolicy]:
    """Resolve (if needed) and load a REF for evaluation."""
    resolved = ref if isinstance(ref, ResolvedPolicy) else resolve_policy_ref(ref, artifacts)
    actor = load_actor(resolved.spec, resolved.weights, resolved.ref)
    return ControllerPolicy(actor, resolved.ref, resolved.job_dir), resolved
