# R-MADDPG's networks trained by SHAC (short-horizon actor-critic through the differentiable game,
# agents/rmaddpg/shac.py, docs/shac.md), rl-zoo style: keyed by env id, `default` applies to all.
# This recipe fine-tunes a trained model: `effcomm train --init-from MODEL.zip --hyperparams-file
# agents/hyperparams/rmaddpg_shac.yml`. Its warm start is off (the model brings its actors) and so is the
# R-MADDPG phase; for the whole route from scratch add the default recipe's warm start, e.g.
# `--hyperparams "warm_start={updates: 2500, batch_size: 256}"`.
default:
  n_timesteps: 0              # R-MADDPG env steps after SHAC
  n_envs: 32
  learning_rate: 1.0e-3       # R-MADDPG's (unused while n_timesteps is 0)
  gamma: 0.99
  tau: 0.05
  batch_size: 1024
  noise_decay: 1500
  noise_scale: 1.0
  noise_min: 0.0
  buffer_size: 1_000_000
  learning_starts: 10_000
  train_freq: 1
  gradient_steps: 2
  policy_delay: 2
  max_grad_norm: null
  actor_start: 0
  target_policy_noise: 0.0
  target_noise_clip: 0.5
  policy_kwargs:
    net_arch: [64, 64]        # Table I
    gru_size: 64
  eval_freq: 32_000
  eval_episodes: 50_000       # fixed evaluation set (stream seed + 2e6); both actor sets at each evaluation
  checkpoint_freq: 320_000
  final_eval_episodes: 100_000  # the final model on held-out episodes (stream seed + 3e6): final_eval.json
  warm_start: {updates: 0}
  warm_start_eval_every: 250
  shac:                       # agents.rmaddpg.shac.ShacOptions
    updates: 4000
    horizon: 15               # h: three windows a 45-step episode
    batch_size: 1024          # B episodes side by side; ended ones are replaced at once
    learning_rate: 1.0e-4     # the actors' Adam step, decaying linearly to final_learning_rate
    final_learning_rate: 1.0e-5
    critic_learning_rate: 1.0e-3
    critic_iterations: 4      # passes over each window's B·h states
    critic_minibatches: 4
    lam: 0.95                 # TD(λ)
    gamma: 0.99
    max_grad_norm: 1.0
    value_net_arch: [128, 128]
    value_tau: 0.8            # target value net ψ⁻ ← 0.8 ψ + 0.2 ψ⁻
    actor_tau: 0.05           # averaged actors θ̄ ← 0.05 θ + 0.95 θ̄
    critic_warmup: 200        # value-only updates first: the fine-tuned actors wait for a fitted value
    deploy: online
    memory_gradient: false    # the end value's gradient reaches the actors through the position only
  shac_eval_every: 250        # SHAC updates between evaluations (shac_evaluations.csv)

effcomm/GuideScout-v0: {}

effcomm/GuideScoutNoContext-v0: {}

effcomm/GuideScoutSNR-v0: {}

effcomm/GuideScoutSmall-v0:
  shac: {updates: 200, horizon: 5, batch_size: 256, learning_rate: 1.0e-3, final_learning_rate: 1.0e-4,
         critic_warmup: 20}
  shac_eval_every: 50
  eval_episodes: 4_096
  final_eval_episodes: 4_096
