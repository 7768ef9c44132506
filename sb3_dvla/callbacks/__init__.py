"""SB3 callbacks of the RL recipe: critic warm-up, start from an SFT zip, value replay, metrics, same-variation
group advantages and resumable checkpoints. Each works with stock ``PPO`` (no subclass)."""
