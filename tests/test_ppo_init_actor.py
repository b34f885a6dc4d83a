"""A PPO planner stage may start from another PPO planner stage's actor and critic (PlannerStage.init_actor): a
reward changed on a planner that already does the task, without training it again from scratch."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from conftest import SPECS
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.learn.controller_policy import ACTOR_FILE, CRITIC_FILE
from hilma.learn.ppo import checkpoints, load_checkpoint
from hilma.run.context import JobContext
from hilma.run.jobs.dribble import run_planner_job
from hilma.spec.catalog import load_experiment
from hilma.store import ArtifactStore, pretrained_dir
from hilma.storage import atomic_write_json

FINETUNE = """extends: {base}
name: dribble_finetune
stages:
  - name: finetune
    kind: train_planner
    controller: controller
{init}    task: {{kind: dribble, episode_length_s: 1.5, rewards: {{ball_velocity: {{weight: 2.0, params: {{sigma_m2_s2: 0.1}}}}}}}}
    observation: {{history_steps: 0, privileged_critic: {privileged}}}
    algorithm: {{kind: ppo, gamma: 0.95, entropy_coef: 0.001, num_steps_per_env: 6, num_mini_batches: 2{algorithm}}}
    budget: {{num_envs: 2, iterations: {iterations}, checkpoint_every: 1}}
"""


def _experiment(tmp_path: Path, init: str | None = "dribble_symmetric", privileged: bool = True,
                iterations: int = 1, algorithm: str = ""):
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "finetune.yaml"
    path.write_text(FINETUNE.format(base=SPECS / "dribble.yaml", init=f"    init_actor: {init}\n" if init else "",
                                    privileged=str(privileged).lower(), iterations=iterations,
                                    algorithm=f", {algorithm}" if algorithm else ""))
    return load_experiment(path)


def _ctx(tmp_path: Path, **kw) -> JobContext:
    exp, suites = _experiment(tmp_path, **kw)
    graph = compile_experiment(exp, suites)
    store = ArtifactStore(tmp_path / "art")
    source = store.result(graph.job("dribble_symmetric").hash)  # pretrained:dribble
    controller = store.result(graph.job("controller").hash)
    assert source is not None and controller is not None and source.path == pretrained_dir("dribble")
    job = graph.job("finetune")
    d = store.job_dir(job.hash)
    d.mkdir(parents=True)
    atomic_write_json(d / "spec.json", job.spec.dump())
    return JobContext(job=job, dir=d, inputs={"controller": controller, "dribble_symmetric": source}, run=None,
                      num_cpus=2)


def _actor(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path)["actor_state_dict"]


def _gap(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    """The largest change of a weight, a normaliser's mean or std, or the action std (not the normaliser's count)."""
    return max(float((a[k] - b[k]).abs().max()) for k in b if not k.endswith("count"))


def test_a_ppo_planner_starts_from_the_named_stages_actor_and_critic(tmp_path, capsys):
    source = _actor(pretrained_dir("dribble") / ACTOR_FILE)
    ctx = _ctx(tmp_path / "init")
    assert run_planner_job(ctx)["iterations"] == 1
    assert "actor and critic initialised from dribble_symmetric's actor.pt, critic.pt" in capsys.readouterr().out
    # one PPO iteration (10 Adam steps at 1e-3) moves a weight by ~1e-2 at most; a fresh actor is far from the source
    assert _gap(_actor(checkpoints(ctx.checkpoint_dir)[0]), source) < 0.05
    fresh = _ctx(tmp_path / "fresh", init=None)  # the same stage with fresh networks
    run_planner_job(fresh)
    assert _gap(_actor(checkpoints(fresh.checkpoint_dir)[0]), source) > 0.2
    # the job exports its critic beside its actor, equal to its last checkpoint's
    last = load_checkpoint(checkpoints(ctx.checkpoint_dir)[0])
    critic = load_checkpoint(ctx.dir / CRITIC_FILE)["critic_state_dict"]
    assert _gap(critic, last["critic_state_dict"]) == 0.0
    # run again, the job finds its own checkpoint: the source is not loaded over it
    capsys.readouterr()
    run_planner_job(ctx)
    assert "initialised" not in capsys.readouterr().out


def test_a_fine_tune_given_a_longer_budget_continues_itself_not_the_source(tmp_path, capsys):
    """A fine-tune stage's budget raised after it finished is another job of the same lineage: it continues the
    shorter job's last checkpoint (what the fine-tune learnt), and the source's actor is not loaded over it."""
    short = _ctx(tmp_path)
    run_planner_job(short)
    trained = _actor(checkpoints(short.checkpoint_dir)[0])
    capsys.readouterr()
    longer = _ctx(tmp_path, iterations=2)
    assert longer.job.hash != short.job.hash
    assert run_planner_job(longer)["iterations"] == 2
    out = capsys.readouterr().out
    assert f"continuing job {short.job.hash} (same spec but its budget) from iteration 1" in out
    # rsl-rl names a checkpoint by its last iteration, 0-based: model_0.pt holds one iteration
    assert "initialised" not in out and "resuming from model_0.pt at iteration 1" in out
    assert out.count("it 2/2 ") == 1  # one progress line per iteration, though the end saves it twice
    # its second iteration trained on from the shorter job's weights (one iteration moves a weight by ~1e-2 at most)
    assert _gap(_actor(longer.checkpoint_dir / "model_1.pt"), trained) < 0.05


def test_the_exported_actor_and_critic_are_a_start_without_checkpoints(tmp_path, capsys):
    """A source pulled from an artifact store comes without its checkpoints: policy/actor.pt and policy/critic.pt
    are enough."""
    first = _ctx(tmp_path / "first")
    run_planner_job(first)
    exported = tmp_path / "exported"
    for name in (ACTOR_FILE, CRITIC_FILE):
        (exported / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(first.dir / name, exported / name)
    ctx = _ctx(tmp_path / "second")
    ctx.inputs["dribble_symmetric"] = ctx.inputs["dribble_symmetric"].model_copy(update={"dir": str(exported)})
    run_planner_job(ctx)
    assert "initialised from dribble_symmetric's actor.pt, critic.pt" in capsys.readouterr().out
    assert _gap(_actor(checkpoints(ctx.checkpoint_dir)[0]), _actor(exported / ACTOR_FILE)) < 0.05
    (exported / CRITIC_FILE).unlink()  # neither critic.pt nor a checkpoint: one line
    again = _ctx(tmp_path / "third")
    again.inputs["dribble_symmetric"] = again.inputs["dribble_symmetric"].model_copy(update={"dir": str(exported)})
    with pytest.raises(HilmaUserError) as err:
        run_planner_job(again)
    assert len(err.value.lines) == 1 and "holds neither policy/critic.pt nor a PPO checkpoint" in str(err.value)


def test_a_source_exported_before_critic_pt_starts_from_its_last_checkpoint(tmp_path, capsys):
    """A PPO job exported before policy/critic.pt existed (its actor.pt and checkpoints only): its last checkpoint,
    read where it lies, is the start."""
    old = tmp_path / "old_source"
    shutil.copytree(pretrained_dir("dribble"), old, ignore=shutil.ignore_patterns("critic.pt"))
    assert not (old / CRITIC_FILE).exists()
    last = checkpoints(old / "checkpoints")[0]
    ctx = _ctx(tmp_path / "ckpt")
    ctx.inputs["dribble_symmetric"] = ctx.inputs["dribble_symmetric"].model_copy(update={"dir": str(old)})
    run_planner_job(ctx)
    assert f"initialised from dribble_symmetric's {last.name} ({old})" in capsys.readouterr().out
    assert _gap(_actor(checkpoints(ctx.checkpoint_dir)[0]), _actor(last)) < 0.05
    assert sorted(p.name for p in (old / "checkpoints").iterdir()) == sorted(
        p.name for p in (pretrained_dir("dribble") / "checkpoints").iterdir())  # nothing renamed in the source


def test_networks_that_do_not_fit_are_one_line(tmp_path):
    ctx = _ctx(tmp_path, privileged=False)  # the critic sees fewer observations than the source's
    with pytest.raises(HilmaUserError) as err:
        run_planner_job(ctx)
    assert len(err.value.lines) == 1
    assert "stages.finetune.init_actor: dribble_symmetric's critic does not fit this planner's (size mismatch for" \
        in str(err.value)


def test_init_actor_names_a_planner_of_the_same_learner(tmp_path):
    path = tmp_path / "mixed.yaml"
    path.write_text(f"extends: {SPECS / 'navload_rlpd.yaml'}\nname: mixed\nstages:\n"
                    "  - name: ppo_navload\n    kind: train_planner\n    controller: controller\n"
                    "    init_actor: base_planner\n    algorithm: {kind: ppo}\n")
    with pytest.raises(HilmaUserError, match=r"init_actor: 'base_planner' is trained by droq, this planner by ppo"):
        load_experiment(path)
    path.write_text(f"extends: {SPECS / 'dribble.yaml'}\nname: mixed\nstages:\n"
                    "  - name: droq_dribble\n    kind: train_planner\n    controller: controller\n"
                    "    init_actor: dribble_planner\n    algorithm: {kind: droq}\n")
    with pytest.raises(HilmaUserError, match=r"init_actor: 'dribble_planner' is trained by ppo, this planner by droq"):
        load_experiment(path)


def _asymmetry(actor_state: dict[str, torch.Tensor], ctx: JobContext) -> float:
    """Mean squared gap between the actor's mean action on mirrored observations and the mirror of its mean action
    (rsl-rl's mirror loss), over observations drawn from the actor's own normaliser statistics."""
    from tensordict import TensorDict

    from hilma.compile.symmetry import planner_action_mirror, planner_obs_mirror
    from hilma.learn.ppo import build_ppo_actor

    stage, spec = ctx.stage, ctx.job.spec
    mean, std = actor_state["obs_normalizer._mean"], actor_state["obs_normalizer._std"]
    actor = build_ppo_actor(stage.algorithm, mean.shape[-1], 17)
    actor.load_state_dict(actor_state)
    gen = torch.Generator().manual_seed(0)
    obs = mean + std * torch.randn(1024, mean.shape[-1], generator=gen)
    om, am = planner_obs_mirror(stage.task, stage.observation), planner_action_mirror(spec.residual, spec.gait)
    with torch.no_grad():
        a = actor(TensorDict({"policy": obs}, batch_size=[len(obs)]))
        b = actor(TensorDict({"policy": om(obs)}, batch_size=[len(obs)]))
    return float(((b - am(a)) ** 2).mean())


def test_symmetry_s_mirror_loss_makes_a_planner_more_symmetric(tmp_path, capsys):
    """rsl-rl's Symmetry extension over the Dribble mirror (PPOSpec.symmetry): from the same fresh networks (which
    are not mirror-symmetric), two iterations with a heavy mirror loss leave the actor clearly more symmetric than two
    without it."""
    plain = _ctx(tmp_path / "plain", init=None, iterations=2)
    sym = _ctx(tmp_path / "sym", init=None, iterations=2,
               algorithm="symmetry: {data_augmentation: true, mirror_loss_coef: 100}")
    run_planner_job(plain)
    assert "symmetry" not in capsys.readouterr().out
    run_planner_job(sym)
    assert "left-right symmetry in the update: data augmentation True, mirror loss weight 100.0" in \
        capsys.readouterr().out
    after_plain = _asymmetry(_actor(checkpoints(plain.checkpoint_dir)[0]), plain)
    after_sym = _asymmetry(_actor(checkpoints(sym.checkpoint_dir)[0]), sym)
    assert after_sym < 0.7 * after_plain, (after_sym, after_plain)


def test_symmetry_without_a_privileged_critic_and_with_the_mirror_loss_alone(tmp_path, capsys):
    """The batch then holds the "policy" group only, and rsl-rl mirrors observations and actions apart."""
    ctx = _ctx(tmp_path, init=None, privileged=False, algorithm="symmetry: {mirror_loss_coef: 1.0}")
    assert run_planner_job(ctx)["iterations"] == 1
    assert "data augmentation False, mirror loss weight 1.0" in capsys.readouterr().out
    assert "Mean symmetry loss" in (ctx.dir / "rsl_rl.log").read_text()
