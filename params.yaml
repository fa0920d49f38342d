# flock's parameters: the paper's Tables 1 and 2 (see docs/spec.md).
# Every flock command and DVC stage reads this file; override with --set section.key=value.
env:
  size: 50.0
  population: 10
  inner_radius: 3.0
  outer_radius: 10.0
  border_distance: 10.0
  alignment_strength: 0.3
  cohesion_strength: 0.005
  separation_strength: 0.1
  border_strength: 0.5
  update: sequential
  episode_steps: 50
  w_f: 1.0
  w_g: 1.0
  grouping_offset: 10.0
  # docs/spec.md, section 8: fixed (the paper's radii above) or per_episode (each episode draws R_i and R_o
  # uniformly from these ranges, after its world, from the same generator)
  radii: fixed
  inner_radius_range: [2.0, 4.0]
  outer_radius_range: [6.0, 14.0]
  # docs/spec.md, section 8: append (inner, outer) to the observation (13 values), the reference for memory
  observe_radii: false
reward:
  # docs/rewards.md: the reward the learning stages train on. The world's reward above (env.w_f, env.w_g)
  # defines a*, is what datasets store and is what every score measures; paper with the world's weights
  # trains on exactly that. flocking: the next observation's alignment, cohesion, separation and
  # isolation, each weighted, with no look-ahead at the Reynolds velocity.
  kind: paper
  w_f: 1.0
  w_g: 1.0
  alignment: 1.0
  cohesion: 1.0
  separation: 1.0
  isolation: 1.0
generate:
  # 1000 episodes = the 50,000 expert transitions of the results table. epsilon: the pipeline's
  # dataset takes a uniformly random action 30% of the time (every step still labelled with a*),
  # which gives BC recovery examples and offline RL action coverage; `flock generate` outside
  # this project defaults to 0.
  episodes: 1000
  seed: 0
  policy: expert
  epsilon: 0.3
  actions: discrete
  shard_episodes: 250
  batch_worlds: 1000
evaluate:
  # the results table averages 1000 episodes, so a normalized score has a standard error near 0.004
  # (evaluations during training: <stage>.eval_episodes = 20, the paper's 1000 steps)
  episodes: 1000
  seed: 1000000000
# each driver's run settings: the epochs loop of behaviour cloning, the offline and the online driver.
# compile: the update step is compiled (torch.compile) when the run makes at least compile_min_updates
# updates (auto), always (on) or never (off, the eager reference); compiled graphs are kept in
# compile_cache between runs (empty: ~/.cache/flock/compile)
bc:
  epochs: 40
  val_fraction: 0.1
  patience: 6
  seed: 0
  eval_episodes: 20
  compile: auto
  compile_min_updates: 50000
  compile_cache: ""
offline:
  steps: 20000
  eval_every: 5000
  seed: 0
  eval_episodes: 20
  compile: auto
  compile_min_updates: 50000
  compile_cache: ""
online:
  steps: 500000
  finetune_steps: 100000
  num_envs: 8
  learning_starts: 1000
  buffer_size: 100000
  eval_every: 10000
  checkpoint_every: 50000
  seed: 0
  eval_episodes: 20
  compile: auto
  compile_min_updates: 50000
  compile_cache: ""
# flock train --stage dagger (docs/dagger.md): round 0 clones a* on `episodes` expert episodes; round r rolls
# out a* with probability beta_r = max(0, beta_start * (1 - r / beta_rounds)), else the last policy, labels every
# visited state with a*, and clones on all rounds so far with the bc driver's settings
dagger:
  rounds: 20
  episodes: 50
  beta_start: 1.0
  beta_rounds: 15
  warm_start: false
  world_seed: 2000000
  eval_episodes: 100
  # each round's first episodes in round_<rr>/rollouts.rrd, where the learner's own action is not a*'s marked
  record_episodes: 5
# each algorithm's numbers; offline_<key> and finetune_<key> replace <key> in the offline stage and when
# fine-tuning from --init
cloning:
  # the supervised step of bc, cbc and rbc (each clones into its algorithm's network)
  batch_size: 256
  lr: 0.001
  label_temperature: 0.1
ddqn:
  # Double DQN and DQN: paper Table 2 online from scratch
  hidden: [64, 32, 16]
  negative_slope: 0.01
  gamma: 0.9
  lr: 0.001
  batch_size: 34
  target_update: 20000
  train_freq: 1
  eps_start: 0.9
  eps_end: 0.01
  eps_decay_steps: 250000
  cql_alpha: 0.0
  all_actions: false
  freeze_bn: false
  # evaluations during training: the driver's 20 from scratch (the paper's curve), 600 offline and when
  # fine-tuning, so that "best" and "last five" mean something (docs/finetuning.md)
  eval_episodes: 0
  offline_eval_episodes: 600
  # offline_all_actions: every stored state backs up all nine actions, their rewards and next states
  # recomputed from the stored worlds; with offline_all_actions: false, offline_cql_alpha 1.0 works best
  offline_lr: 0.0001
  offline_batch_size: 256
  offline_target_update: 2000
  offline_all_actions: true
  offline_cql_alpha: 0.0
  finetune_lr: 0.0001
  finetune_batch_size: 34
  finetune_eps_start: 0.05
  finetune_cql_alpha: 0.1
  finetune_freeze_bn: true
  finetune_eval_episodes: 600
  finetune_method: dataset
  wsrl_steps: 5000
drqn:
  # docs/spec.md, section 9: Linear 64 -> LeakyReLU -> LSTM 64 -> 32 -> 16 -> 9, no BatchNorm; whole episodes
  # replayed from a zero state (17 episodes every 25 steps = Table 2's 34 transitions per step)
  cell: lstm
  input_size: 64
  memory_size: 64
  head: [32, 16]
  negative_slope: 0.01
  gamma: 0.9
  lr: 0.001
  batch_episodes: 17
  train_every: 25
  target_update: 20000
  eps_start: 0.9
  eps_end: 0.01
  eps_decay_steps: 250000
  # evaluations during training in place of the driver's <stage>.eval_episodes: 600, as for the
  # continuous learners, so that "best" and "last five" mean something
  eval_episodes: 600
  cql_alpha: 0.0
  all_actions: false
  offline_lr: 0.0001
  offline_batch_episodes: 5
  offline_target_update: 2000
  offline_all_actions: true
  offline_cql_alpha: 0.0
  finetune_lr: 0.0001
  finetune_eps_start: 0.05
  finetune_cql_alpha: 0.1
  finetune_method: dataset
  wsrl_steps: 5000
td3:
  # continuous actions (docs/spec.md, section 7): DDPG = TD3 with twin_critics, policy_delay and target_noise off;
  # TD3+BC = TD3 plus a BC term towards a*_c; continuous BC clones into its actor (cloning section)
  actor_hidden: [64, 32, 16]
  critic_hidden: [64, 64]
  negative_slope: 0.01
  gamma: 0.9
  layer_norm: false
  twin_critics: true
  policy_delay: 2
  target_noise: 0.2
  noise_clip: 0.5
  tau: 0.005
  actor_lr: 0.001
  critic_lr: 0.001
  batch_size: 34
  offline_batch_size: 256
  # evaluations during training in place of the driver's <stage>.eval_episodes: 600 put the standard
  # error of a score near 0.005 (20 leave it near 0.03), so "best" and "last five" mean something
  eval_episodes: 600
  explore_noise: 0.1
  random_steps: 10000
  # the pipeline's TD3+BC weighs the Q term at alpha 0.5 (Fujimoto & Gu's 2.5 is the default outside
  # this project): at 2.5 the critics' values where the agent sees no neighbour pull it off a*_c
  alpha: 0.5
  normalize_states: true
  bc_target: expert
  # TD3+BC's critics back up 8 sampled velocities per stored state (a*_c, then 7 uniform on the box),
  # their outcomes stepped from the stored worlds, and learn the cloned actor's values for 5000
  # updates before it moves (without both, the actor leaves a*_c wherever the critics extrapolate)
  sampled_actions: 8
  sampled_uniform: 7
  sample_noise: 0.3
  actor_backups: false
  critic_warmup: 5000
  finetune_critic_warmup: 5000
  bc_weight: 0.0
  # docs/finetuning.md: the BC term's weight falls linearly to 0 over this many actor updates (0: it stays)
  bc_anneal: 0
  finetune_random_steps: 0
  finetune_actor_lr: 0.0001
  finetune_critic_lr: 0.0001
  finetune_explore_noise: 0.05
  finetune_bc_weight: 0.0
  symmetric_sampling: true
  # docs/finetuning.md: a policy set, the TD3+BC start frozen beside the learning actor
  finetune_method: pex
  wsrl_steps: 5000
  # the learned actor's velocity is taken where the critics value it this much above the start's
  pex_margin: 0.3
