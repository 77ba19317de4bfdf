# MAA2C, learned configuration: MAA2C's shared actor, centralized critic and A2C loss (hyperparams/maa2c.yml)
# with the learning options of hyperparams/learned/murppo.yml that need no change of algorithm: scan memory,
# relative scan and move, approach shaping (README "Configurations"; docs/model.md §6, §7.2, §9.5).
# Measured against hyperparams/maa2c.yml (the paper's setting) with
#   python -m sb3_murppo.experiments.probe_learning --algo maa2c --config hyperparams/learned/maa2c.yml --episodes 3000
#   sb3-murppo compare --scenario paper --seeds 5 --learned --algos maa2c --runs maa2c-learned
# Train it: python train.py --algo maa2c -conf hyperparams/learned/maa2c.yml --seed 0
default: &maa2c_learned
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 9e5            # 3000 episodes x T=100 x m=3
  env_kwargs:
    scenario: paper
    track_sensing_table: false
    scan_memory: 0.97                 # docs/model.md §6: 8 traces of what this UAV scanned (a replay needs it)
    approach_shaping: 30.0            # docs/model.md §7.2: flying towards the key area pays at once
    shaping_gamma: 1.0                # a plain difference of the potential
  learning_rate: !!float 5e-4
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 1.0
  n_steps: 5
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 10.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True, relative_move=True)"

RadiationSearch-v0:
  <<: *maa2c_learned
