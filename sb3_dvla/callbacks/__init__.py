"""SB3 callbacks of the RL recipe: critic warm-up, start from an SFT zip, value replay, metrics, same-variation
group advantages, resumable checkpoints and a running estimate of the observation statistics. Each works with
stock ``PPO`` (no subclass)."""
