"""3-point motion: the shared container (:mod:`.types`), Unity <-> TorchSaber frames (:mod:`.frames`),
resampling (:mod:`.resample`), normalisation (:mod:`.normalize`) and recording conversion
(:mod:`.convert`).

Import the recording conversions from :mod:`robosaber.motion.convert` (it depends on the replay
readers; this package's ``__init__`` stays light so ``robosaber.motion.types`` imports alone).
"""
