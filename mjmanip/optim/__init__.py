"""Optimisers that know nothing of robots: EvoNorm [D §3.2–3.3] (ask/tell and one-call)."""
from .evonorm import EvoNorm, EvoNormHistory, EvoNormResult, minimize

__all__ = ["EvoNorm", "EvoNormHistory", "EvoNormResult", "minimize"]
