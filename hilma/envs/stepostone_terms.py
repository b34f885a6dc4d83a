"""The StepOStone reward terms (paper Sec. V-A4): plain functions of one planner step's stone contacts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StepOStoneState:
    touched: np.ndarray  # (N,) bool: a leg, calf, trunk or a foot's side touched a stone during the step
    stepped: np.ndarray  # (N,) bool: a foot was on top of a stone during the step
    progress_m: np.ndarray  # (N,) base displacement along the course this step, metres
    commanded_m: float  # what the commanded forward speed walks in one step, metres


def no_leg_contact(s: StepOStoneState) -> np.ndarray:
    """r_contact: 0 if any leg or calf touched a stone, else 1."""
    return (~s.touched).astype(np.float64)


def no_stepping(s: StepOStoneState) -> np.ndarray:
    """r_stepping: 0 if any foot stepped on a stone, else 1."""
    return (~s.stepped).astype(np.float64)


def progress(s: StepOStoneState) -> np.ndarray:
    """[choice] The fraction of the commanded step walked along the course, at most 1: without a progress term
    standing still avoids every stone, and capping it at the command keeps the speed the one commanded."""
    return np.minimum(s.progress_m, s.commanded_m) / s.commanded_m


REWARD_TERMS = {f.__name__: f for f in (no_leg_contact, no_stepping, progress)}
