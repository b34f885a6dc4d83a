"""Job bodies, one module per job kind: build env + learner from the job spec, train or evaluate, report."""
