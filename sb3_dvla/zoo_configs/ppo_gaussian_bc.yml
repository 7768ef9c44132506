# The Gaussian baseline started from the continuous BC anchor (sb3-dvla bc): SB3's PPO with
# sb3_dvla.SquashedGaussianPolicy on the *chunked* envs (the anchor predicts chunks of 8 steps, executed as the DVLA
# policy's are), so its deterministic policy at the start is the anchor itself. Give the anchor with --bc:
#   sb3-dvla train --config zoo_configs/ppo_gaussian_bc.yml --env sb3_dvla/MetaWorld-push-v3 --bc bc.pt \
#     -n 100000 --seed 0 -f logs --eval-freq -1
# Sparse 0/1 success reward (the suite default, as the DVLA recipe); observations are standardised inside the
# policy with the anchor's statistics (so no VecNormalize on observations); rewards are normalised (training only).
# Step size re-tuned on push-v3 (benchmarks/results/bc_tune/results.md; seed 0, 192 updates = 0.78M simulator
# steps, 200 evaluation episodes paired with the anchor's): lr 1e-5. At the first guess's lr 1e-4 one Adam step
# moved the 32-dim chunk distribution far past target_kl (every update stopped early; greedy 0.585 -> 0.015, the
# full-budget run 0.605 -> 0.005); lr 1e-5 lifts it to 0.815 greedy (+0.230 +- 0.030 paired), lr 3e-6 to 0.700,
# lr 1e-5 with 2048-decision updates to 0.795. 4 epochs, target_kl 0.02 and log_std -1 (narrow initial spread
# before the tanh) are the first guess's.
# clip_mean 5 (the mean before the tanh, sb3_dvla.SquashedGaussianPolicy's default): at lr 1e-5 alone the first
# full-budget push-v3 run still drifted after ~250 updates (training success 0.61 -> 0.45, approx KL up to 0.6,
# max |mean| 27): the samples with an action entry at the tanh's float32 clamp carried the approx KL (1.83 per
# sample against 8e-4 without one, after one Adam step; with clip_mean 5 on the same weights 0.0012 over all:
# benchmarks/probes/bc_saturation.py, results/bc_tune/saturation.json). That run was stopped at update 522, not recorded.

default: &bc
  policy: 'SquashedGaussianPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success', 'inner_steps'))"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_envs: 8
  n_timesteps: !!float 1e5  # decisions (8 simulator steps each)
  n_steps: 64
  batch_size: 256
  n_epochs: 4
  learning_rate: !!float 1e-5
  target_kl: 0.02
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0, clip_mean=5.0)"

sb3_dvla/MetaWorld-reach-v3: *bc
sb3_dvla/MetaWorld-push-v3: *bc
sb3_dvla/MetaWorld-pick-place-v3: *bc
sb3_dvla/MetaWorld-MT10-v3: *bc
sb3_dvla/FetchPush-v4: *bc
sb3_dvla/FetchPickAndPlace-v4: *bc
