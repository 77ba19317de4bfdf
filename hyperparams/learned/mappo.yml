# MAPPO, learned configuration: MAPPO's shared actor, centralized critic and loss (hyperparams/mappo.yml) with
# the learning options of hyperparams/learned/murppo.yml that need no change of algorithm: scan memory,
# relative scan and move, approach shaping (README "Configurations"; docs/model.md §6, §7.2, §9.5).
# Measured against hyperparams/mappo.yml (the paper's setting) with
#   python -m sb3_murppo.experiments.probe_learning --algo mappo --config hyperparams/learned/mappo.yml --episodes 3000
#   sb3-murppo compare --scenario paper --seeds 5 --learned --algos mappo --runs mappo-learned
# Train it: python train.py --algo mappo -conf hyperparams/learned/mappo.yml --seed 0
default: &mappo_learned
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True, relative_move=True)"

RadiationSearch-v0:
  <<: *mappo_learned
