"""Upper bounds of sizes in specs: a typo of a few zeros fails validation instead of a job that cannot fit.

Each bound is far above what any shipped spec or the paper uses; what a machine can hold is checked again,
against its CPUs and memory, before jobs start (hilma.run.capacity).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

MAX_ENVS = 16_384  # 4x legged_gym's 4,096 GPU envs; a CPU MuJoCo env takes ~180 KB, so this is ~4 GiB
MAX_ITERATIONS = 1_000_000  # PPO iterations: the paper's controller takes thousands
MAX_ENV_STEPS = 100_000_000  # planner / env steps
MAX_TRANSITIONS = 10_000_000  # replay buffers and collected data: 10x the usual 1M off-policy buffer
MAX_STEPS_PER_ENV = 10_000  # PPO rollout length per env (legged_gym: 24)
MAX_LAYER_WIDTH = 8_192  # units of one hidden layer
MAX_LAYERS = 16  # hidden layers of one network
MAX_ENSEMBLE = 100  # Q networks of DroQ / RLPD (REDQ uses 10)
MAX_BATCH = 65_536  # a minibatch of transitions
MAX_UPDATES_PER_STEP = 1_000  # DroQ's UTD ratio (the paper: 20)
MAX_EPISODES = 10_000  # evaluation episodes / attempts
MAX_EPISODE_S = 3_600.0  # an evaluation episode or attempt: an hour of simulated time
MAX_HISTORY = 100  # observation history steps (the paper: 4)
MAX_IMAGE_PX = 1_024  # a depth image side
MAX_THREADS = 1_024  # worker threads, CPUs of a job or runner

EnvCount = Annotated[int, Field(gt=0, le=MAX_ENVS)]
Width = Annotated[int, Field(gt=0, le=MAX_LAYER_WIDTH)]
Hidden = Annotated[tuple[Width, ...], Field(max_length=MAX_LAYERS)]
Transitions = Annotated[int, Field(gt=0, le=MAX_TRANSITIONS)]
EnvSteps = Annotated[int, Field(gt=0, le=MAX_ENV_STEPS)]
Episodes = Annotated[int, Field(gt=0, le=MAX_EPISODES)]
