"""The runner: Ray scheduling, cache, checkpoints and resume, MLflow tracking."""
