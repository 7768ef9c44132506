# rl-baselines3-zoo hyperparameters for PPO with sb3_dvla's DVLAPolicy, keyed by env id.
# Train:  python -m rl_zoo3.train --algo ppo --env sb3_dvla/TargetChunk-v0 \
#           --conf-file zoo_configs/ppo.yml --gym-packages sb3_dvla -f logs --eval-freq -1
# `--gym-packages sb3_dvla` imports the package, which registers "DVLAPolicy" and the sb3_dvla/... ids.

default: &defaults
  policy: 'DVLAPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"  # also writes is_success to monitor.csv

# The embedded test env: copy the 2 x 2 chunk named by the observation (4 tokens of 8 bins).
# Tuned: reaches 1.0 deterministic success within 8k decisions on 2 CPU cores (tests/test_learning.py).
sb3_dvla/TargetChunk-v0: &target-chunk
  <<: *defaults
  n_envs: 8
  n_timesteps: !!float 8e3
  env_wrapper:
    - sb3_dvla.ActionChunkWrapper:
        chunk_size: 2
  n_steps: 32
  batch_size: 64
  n_epochs: 4
  learning_rate: !!float 3e-4
  gamma: 0.0
  target_kl: 0.03  # without it the summed chunk log-prob makes late updates overshoot (approx_kl > 1)
  policy_kwargs: "dict(n_bins=8, denoising_steps=2)"

# Same task with Dict observations and a per-task number of denoising steps read from obs["task_id"].
sb3_dvla/TargetChunkDict-v0:
  <<: *target-chunk
  policy_kwargs: "dict(n_bins=8, denoising_steps={0: 1, 1: 2, 'default': 4})"
