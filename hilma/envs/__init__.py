"""Environments: the controller env (rsl-rl VecEnv), planner env over a frozen controller, task modules."""
