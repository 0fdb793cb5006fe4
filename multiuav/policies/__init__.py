"""Scripted policies behind one ``predict`` interface (SB3's ``PolicyPredictor`` protocol):
``predict(observation, state=None, episode_start=None, deterministic=True) -> (actions, state)``.
"""

from multiuav.policies.scripted import ShortestPathPolicy

__all__ = ["ShortestPathPolicy"]
