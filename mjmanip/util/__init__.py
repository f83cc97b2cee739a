"""Helpers every layer may use: argument checks, JSON output, progress bars, MuJoCo 3/4 shims.

Nothing here knows about robots, cameras or controllers.
"""
