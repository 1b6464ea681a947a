"""Robo-Saber domain library: game rules, file formats, motion, TorchSaber, players, generator,
tracker and personalised score prediction.

The library never imports ``pipeline`` or ``stages`` and knows nothing of Ray or lake paths.
"""

__version__ = "0.1.0"
