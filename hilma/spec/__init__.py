"""The spec language: typed, frozen pydantic models with the paper's values as defaults (one module per
concern: hilma.spec.experiment, .suite, .runner, .job, .tasks.*). Nothing is imported here, so that the task
registry (hilma.registry) can import task models while the experiment model imports the registry."""
