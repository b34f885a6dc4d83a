"""Learners: rsl-rl PPO glue, DroQ, RLPD, replay buffers, exports."""
