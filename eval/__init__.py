"""Evaluation: rollouts with common random numbers, metrics with bootstrap CIs, figures."""
