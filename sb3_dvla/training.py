"""Compatibility: model zips saved before the package's layout change name ``sb3_dvla.training.ScaledLRAdamW``
in their ``policy_kwargs``; it lives in :mod:`sb3_dvla.optim` now. Nothing else belongs here."""

from sb3_dvla.optim import ScaledLRAdamW

__all__ = ["ScaledLRAdamW"]
