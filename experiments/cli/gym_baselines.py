"""`vaf gym-baselines`: score the VAF and the IAF presets as policies in vaf/ManualGuidance-v0.

The command-line face of experiments/learning/baselines.py (HELP, add_arguments, run: the interface of
experiments/cli/__init__.py's COMMANDS table).
"""

from experiments.learning.baselines import HELP, add_arguments, run

__all__ = ["HELP", "add_arguments", "run"]
