"""Personalised score prediction (paper Sec. 6): a DeepFM over (player, map) trained on human scores
of well-played maps plus Robo-Saber scores of every map, predicting humans' scores on novel maps.

Modules: :mod:`~robosaber.psp.quantile` (normal scores), :mod:`~robosaber.psp.deepfm` (model),
:mod:`~robosaber.psp.data` (map split, training rows), :mod:`~robosaber.psp.fit` (training,
prediction; a DeepFM with a linear-yardstick offset), :mod:`~robosaber.psp.evaluate` (MSE / Pearson r with SEs over fits),
:mod:`~robosaber.psp.baselines`, :mod:`~robosaber.psp.protocol` (repeated map splits x fit seeds, one
truth scale per split, paired bootstrap intervals over players and maps, the shuffled-agent control
and the headroom oracle), :mod:`~robosaber.psp.experiments` (the Fig. 6 ablation's populations),
:mod:`~robosaber.psp.plots`, :mod:`~robosaber.psp.profiles` (designer-facing player profiles),
:mod:`~robosaber.psp.synthetic` (synthetic studies for tests and demos).
"""
