"""Features extractors that turn observations into conditioning *tokens* for the denoiser (issue 45).

An extractor with a ``token_shape = (N, D)`` attribute returns ``(B, N·D)`` features that the denoiser reads as
``N`` tokens of width ``D`` (:class:`sb3_dvla.diffusion.denoiser.Denoiser`, ``cond_tokens``), computed once per
decision and reused for every denoising step and in replay. :class:`MultimodalTokens` makes them from camera
images, instructions and state vectors.
"""

from sb3_dvla.encoders.multimodal import KeypointCNN, MultimodalTokens, SmallCNN

__all__ = ["KeypointCNN", "MultimodalTokens", "SmallCNN"]
