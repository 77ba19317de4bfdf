# MAPPO (Yu et al. 2022 and its reference implementation's defaults): shared actor,
# centralized critic on state(), GAE(0.95), value normalization. Same budget and task
# discount (gamma = 0.9) as MURPPO.
default: &mappo
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 5e-4
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 100                      # team-steps per minibatch
  n_epochs: 10
  max_grad_norm: 10.0
  value_normalization: true
  agent_id_input: false
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

RadiationSearch-v0:
  <<: *mappo
