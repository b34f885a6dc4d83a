"""Table I's training curves: every NavLoad learner logs `train_success_rate` with `samples` at the same step,
also for points an older writer logged before a resume."""

from __future__ import annotations

from hilma import tracking
from hilma.tracking import SAMPLES_KEY, TRAIN_SUCCESS_CURVE, MlflowLogWriter

TAG = "Episode_NavLoad/success"


def _history(run: tracking.Run, key: str) -> list[tuple[int, float]]:
    return sorted((m.step, m.value) for m in run.client.get_metric_history(run.run_id, key))


def test_success_curve_with_samples_and_filled_after_resume(tmp_path):
    uri = tracking.default_tracking_uri(tmp_path)
    run = tracking.Run.create(uri, "curves", tmp_path, "job", {})
    old = MlflowLogWriter(tracking_uri=uri, run_id=run.run_id)  # a writer without curves (before the change)
    for it, value in ((1, 0.0), (2, 0.25)):
        old.add_scalar(TAG, value, it)
    old.flush()
    assert _history(run, TRAIN_SUCCESS_CURVE) == []
    new = MlflowLogWriter(tracking_uri=uri, run_id=run.run_id, curves={TAG: TRAIN_SUCCESS_CURVE},
                          samples_per_it=6144)
    new.add_scalar(TAG, 0.5, 3)
    new.add_scalar("Train/mean_reward", 1.0, 3)
    new.flush()
    assert _history(run, TRAIN_SUCCESS_CURVE) == [(1, 0.0), (2, 0.25), (3, 0.5)]
    assert _history(run, SAMPLES_KEY) == [(1, 6144.0), (2, 12288.0), (3, 18432.0)]
    again = MlflowLogWriter(tracking_uri=uri, run_id=run.run_id, curves={TAG: TRAIN_SUCCESS_CURVE},
                            samples_per_it=6144)
    again.flush()
    assert len(_history(run, TRAIN_SUCCESS_CURVE)) == 3  # nothing logged twice
