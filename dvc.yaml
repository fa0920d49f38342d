# flock's pipeline: `dvc repro` rebuilds exactly what a change in params.yaml or the code touches.
# Every number lives in params.yaml; `dvc dag` shows the stages in this order.
stages:
  generate:
    desc: Reynolds-expert episodes (with generate.epsilon random actions, all labelled with a*) into MCAP
    cmd: flock generate --out data/dataset --rrd data/dataset.rrd --no-progress
    deps:
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - generate
    outs:
      - data/dataset
      - data/dataset.rrd

  bc:
    desc: behaviour cloning of a* (cross-entropy, early stopping on validation agreement)
    cmd: flock train --stage bc --data data/dataset --out data/bc --no-progress
    deps:
      - data/dataset
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/bc/model.pt
      - data/bc/checkpoint.pt
      - data/bc/config.yaml
      - data/bc/timing.json
      - data/bc/curve.png
      - data/bc/run.rrd
    metrics:
      - data/bc/metrics.json:
          cache: false
    plots:
      - data/bc/curve.csv:
          cache: false
          x: step
          y: eval_reward

  offline:
    desc: offline Double DQN from the BC checkpoint, backing up all nine actions of every stored state
    cmd: flock train --stage offline --data data/dataset --init data/bc/model.pt --out data/offline --no-progress
    deps:
      - data/dataset
      - data/bc/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/offline/model.pt
      - data/offline/checkpoint.pt
      - data/offline/config.yaml
      - data/offline/timing.json
      - data/offline/curve.png
      - data/offline/run.rrd
    metrics:
      - data/offline/metrics.json:
          cache: false
    plots:
      - data/offline/curve.csv:
          cache: false
          x: step
          y: eval_reward

  online:
    desc: online Double DQN fine-tuning from the offline checkpoint, replay seeded with the dataset
    cmd: flock train --stage online --init data/offline/model.pt --data data/dataset --out data/online --no-progress
    deps:
      - data/dataset
      - data/offline/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - ddqn
      - evaluate
      - online.num_envs
      - online.learning_starts
      - online.checkpoint_every
      - online.seed
      - online.finetune_steps
      - online.buffer_size
      - online.eval_every
      - online.eval_episodes
      - online.compile
      - online.compile_min_updates
      - online.compile_cache
    outs:
      - data/online/model.pt
      - data/online/checkpoint.pt
      - data/online/config.yaml
      - data/online/timing.json
      - data/online/curve.png
      - data/online/run.rrd
    metrics:
      - data/online/metrics.json:
          cache: false
    plots:
      - data/online/curve.csv:
          cache: false
          x: step
          y: eval_reward

  online_scratch:
    desc: the paper's setting, Double DQN from scratch with Table 2 (500,000 steps)
    cmd: flock train --stage online --out data/online_scratch --no-progress
    deps:
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - ddqn
      - evaluate
      - online.steps
      - online.num_envs
      - online.learning_starts
      - online.checkpoint_every
      - online.seed
      - online.buffer_size
      - online.eval_every
      - online.eval_episodes
      - online.compile
      - online.compile_min_updates
      - online.compile_cache
    outs:
      - data/online_scratch/model.pt
      - data/online_scratch/checkpoint.pt
      - data/online_scratch/config.yaml
      - data/online_scratch/timing.json
      - data/online_scratch/curve.png
      - data/online_scratch/run.rrd
    metrics:
      - data/online_scratch/metrics.json:
          cache: false
    plots:
      - data/online_scratch/curve.csv:
          cache: false
          x: step
          y: eval_reward

  generate_continuous:
    desc: continuous-action episodes of the expert a*_c (docs/spec.md, section 7; generate.epsilon uniform velocities), labelled with a*_c and a*
    cmd: flock generate --actions continuous --out data/dataset_continuous --rrd data/dataset_continuous.rrd --no-progress
    deps:
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - generate.episodes
      - generate.seed
      - generate.policy
      - generate.epsilon
      - generate.shard_episodes
      - generate.batch_worlds
    outs:
      - data/dataset_continuous
      - data/dataset_continuous.rrd

  cbc:
    desc: continuous behaviour cloning, regression on a*_c with early stopping on validation
    cmd: flock train --stage bc --algo cbc --data data/dataset_continuous --out data/cbc --no-progress
    deps:
      - data/dataset_continuous
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - cloning
      - bc
      - td3
      - evaluate
    outs:
      - data/cbc/model.pt
      - data/cbc/checkpoint.pt
      - data/cbc/config.yaml
      - data/cbc/timing.json
      - data/cbc/curve.png
      - data/cbc/run.rrd
    metrics:
      - data/cbc/metrics.json:
          cache: false
    plots:
      - data/cbc/curve.csv:
          cache: false
          x: step
          y: eval_reward

  td3bc:
    desc: TD3+BC offline from the continuous BC actor (alpha 0.5, normalized states)
    cmd: flock train --stage offline --algo td3bc --data data/dataset_continuous --init data/cbc/model.pt --out data/td3bc --no-progress
    deps:
      - data/dataset_continuous
      - data/cbc/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - offline
      - td3
      - evaluate
    outs:
      - data/td3bc/model.pt
      - data/td3bc/checkpoint.pt
      - data/td3bc/config.yaml
      - data/td3bc/timing.json
      - data/td3bc/curve.png
      - data/td3bc/run.rrd
    metrics:
      - data/td3bc/metrics.json:
          cache: false
    plots:
      - data/td3bc/curve.csv:
          cache: false
          x: step
          y: eval_reward

  td3:
    desc: TD3 fine-tuning from the TD3+BC checkpoint (100,000 steps, WSRL; docs/finetuning.md)
    cmd: flock train --stage online --algo td3 --init data/td3bc/model.pt --out data/td3 --no-progress
    deps:
      - data/td3bc/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - evaluate
      - td3
      - online.num_envs
      - online.learning_starts
      - online.checkpoint_every
      - online.seed
      - online.finetune_steps
      - online.buffer_size
      - online.eval_every
      - online.eval_episodes
      - online.compile
      - online.compile_min_updates
      - online.compile_cache
    outs:
      - data/td3/model.pt
      - data/td3/checkpoint.pt
      - data/td3/config.yaml
      - data/td3/timing.json
      - data/td3/curve.png
      - data/td3/run.rrd
    metrics:
      - data/td3/metrics.json:
          cache: false
    plots:
      - data/td3/curve.csv:
          cache: false
          x: step
          y: eval_reward

  evaluate:
    desc: every policy, plus random and the expert, on the same evaluation worlds
    cmd: >-
      flock evaluate --out data/evaluate --each random=random --each expert=expert
      --each bc=data/bc/model.pt --each offline=data/offline/model.pt --each online=data/online/model.pt
      --each online_scratch=data/online_scratch/model.pt
      --each random_continuous=random:continuous --each expert_continuous=expert:continuous
      --each cbc=data/cbc/model.pt --each td3bc=data/td3bc/model.pt --each td3=data/td3/model.pt
    deps:
      - data/bc/model.pt
      - data/offline/model.pt
      - data/online/model.pt
      - data/online_scratch/model.pt
      - data/cbc/model.pt
      - data/td3bc/model.pt
      - data/td3/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
    params:
      - env
      - evaluate
    outs:
      - data/evaluate/random.rrd
      - data/evaluate/expert.rrd
      - data/evaluate/bc.rrd
      - data/evaluate/offline.rrd
      - data/evaluate/online.rrd
      - data/evaluate/online_scratch.rrd
      - data/evaluate/random_continuous.rrd
      - data/evaluate/expert_continuous.rrd
      - data/evaluate/cbc.rrd
      - data/evaluate/td3bc.rrd
      - data/evaluate/td3.rrd
    metrics:
      - data/evaluate/random.json:
          cache: false
      - data/evaluate/expert.json:
          cache: false
      - data/evaluate/bc.json:
          cache: false
      - data/evaluate/offline.json:
          cache: false
      - data/evaluate/online.json:
          cache: false
      - data/evaluate/online_scratch.json:
          cache: false
      - data/evaluate/random_continuous.json:
          cache: false
      - data/evaluate/expert_continuous.json:
          cache: false
      - data/evaluate/cbc.json:
          cache: false
      - data/evaluate/td3bc.json:
          cache: false
      - data/evaluate/td3.json:
          cache: false

  report:
    desc: results table, learning curves (paper Figure 3) and a 200-step frame strip (Figure 4)
    cmd: flock report --data data --out data/report
    deps:
      - data/evaluate/random.json
      - data/evaluate/expert.json
      - data/evaluate/bc.json
      - data/evaluate/offline.json
      - data/evaluate/online.json
      - data/evaluate/online_scratch.json
      - data/evaluate/random_continuous.json
      - data/evaluate/expert_continuous.json
      - data/evaluate/cbc.json
      - data/evaluate/td3bc.json
      - data/evaluate/td3.json
      - data/bc/curve.csv
      - data/offline/curve.csv
      - data/online/curve.csv
      - data/online_scratch/curve.csv
      - data/cbc/curve.csv
      - data/td3bc/curve.csv
      - data/td3/curve.csv
      - data/online/model.pt
      - flock/__init__.py
      - flock/cli
      - flock/config
      - flock/errors.py
      - flock/files.py
      - flock/world
      - flock/records.py
      - flock/record_fields.py
      - flock/envs
      - flock/rollout.py
      - flock/metrics.py
      - flock/evaluate.py
      - flock/data
      - flock/learn
      - flock/viz
      - flock/pipeline
      - flock/stats.py
    params:
      - env
      - evaluate
    outs:
      - data/report
