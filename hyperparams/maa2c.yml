# MAA2C: shared actor, centralized critic, 5-step returns, entropy bonus (A2C defaults).
default: &maa2c
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 5e-4
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 1.0
  n_steps: 5
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 10.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

RadiationSearch-v0:
  <<: *maa2c
