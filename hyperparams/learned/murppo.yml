# MURPPO, learned configuration (README "Learned configurations"): measured against
# hyperparams/murppo.yml (the paper's setting) with benchmarks/compare.py.
default: &murppo_learned
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 1e-4
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 100
  n_epochs: 10
  max_grad_norm: 0.5
  epsilon_greedy: false
  warm_start:
    teacher: sweep
    episodes: 300
    gradient_steps: 3000
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True)"

RadiationSearch-v0:
  <<: *murppo_learned
