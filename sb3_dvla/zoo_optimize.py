"""Import this module (``--gym-packages sb3_dvla sb3_dvla.zoo_optimize``) to make ``python -m rl_zoo3.train
--optimize`` sample DVLA settings (:mod:`sb3_dvla.tuning`); ``sb3-dvla train --optimize`` adds it."""

from __future__ import annotations

from sb3_dvla.tuning import install

install()
