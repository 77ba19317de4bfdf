# MURPPO, learned configuration with the team bearing (docs/model.md §6): hyperparams/learned/murppo.yml plus
# team_bearing, 6 observation floats per emitter that point each UAV at the team's pooled estimate (or,
# before the team has one, at the nearest key-area centre). Measured against the paper's setting, the learned
# configuration, bayes and the sweep in docs/results.md "The team bearing".
# Train it: python train.py --algo murppo -conf hyperparams/learned/murppo-bearing.yml --seed 0
default: &murppo_learned
  policy: MlpPolicy
  n_envs: 16                          # 1600 samples per UAV per update: less noisy advantages
  n_timesteps: !!float 9e5            # 3000 episodes x T=100 x m=3
  env_kwargs:
    scenario: paper
    track_sensing_table: false
    scan_memory: 0.97                 # docs/model.md §6: 8 traces of what this UAV scanned (a replay needs it)
    approach_shaping: 30.0            # docs/model.md §7.2: flying towards the key area pays at once
    team_bearing: true                # docs/model.md §6: the bearing to the team's pooled estimate
    shaping_gamma: 1.0                # a plain difference of the potential
  learning_rate: !!float 3e-4         # actor
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 400
  n_epochs: 10
  max_grad_norm: 0.5
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.1
  exploration_decay: 0.99
  epsilon_breaks_hold: false          # ε never breaks a detection hold
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True, relative_move=True)"

RadiationSearch-v0:
  <<: *murppo_learned
