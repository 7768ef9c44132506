"""The discrete-diffusion core: action tokens, the K-step sampler and its exact replay.

Ground floor of the package: nothing here imports from the rest of ``sb3_dvla``.

- :mod:`~sb3_dvla.diffusion.tokenizer`: action chunk ``(H, D)`` ↔ ``L = H·D`` bin tokens;
- :mod:`~sb3_dvla.diffusion.schedule`: how many positions each of the K steps reveals;
- :mod:`~sb3_dvla.diffusion.steps`: K per row (fixed, or per task for hybrid K);
- :mod:`~sb3_dvla.diffusion.path`: the sampled denoising path and its storage codes;
- :mod:`~sb3_dvla.diffusion.denoiser`: the transformer ``logits_θ(x_k, s)``;
- :mod:`~sb3_dvla.diffusion.sampler`: K-step masked denoising with Gumbel-top-k unmasking;
- :mod:`~sb3_dvla.diffusion.replay`: the stored path's log-prob and entropy, replayed exactly.
"""
