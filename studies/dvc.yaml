# flock's seed study (docs/spec.md, section 10): every stage of the main pipeline over several training seeds,
# each seed scored on the same 1000 evaluation worlds, then the IQM with its 95% bootstrap interval.
#   dvc repro studies/dvc.yaml      (after, or including, the main pipeline's dataset)
# Seeds train together, one ensemble per stage (flock train --seeds); BC trains them one after another.
# Outputs go to data/seeds/<stage>/seed_<k>/; the table and figures to data/seeds/report/.
# Extra from-scratch baselines beyond the paper's own run live here too (scratch_dqn), so that the main
# pipeline keeps the paper's stages and one headline stage per capability within its time budget.
stages:
  seeds_bc:
    desc: behaviour cloning, 5 seeds (each its own train/validation split, initial weights and order)
    wdir: ..
    cmd: flock train --stage bc --data data/dataset --out data/seeds/bc --seeds 5 --no-progress --no-record
    deps:
      - data/dataset
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/seeds/bc

  seeds_offline:
    desc: offline Double DQN, 5 seeds, seed k from BC seed k
    wdir: ..
    cmd: >-
      flock train --stage offline --data data/dataset --init data/seeds/bc/seed_{seed}/model.pt
      --out data/seeds/offline --seeds 5 --no-progress --no-record
    deps:
      - data/dataset
      - data/seeds/bc
      - flock
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/seeds/offline

  seeds_online:
    desc: online Double DQN fine-tuning, 5 seeds, seed k from offline seed k
    wdir: ..
    cmd: >-
      flock train --stage online --init data/seeds/offline/seed_{seed}/model.pt --data data/dataset
      --out data/seeds/online --seeds 5 --no-progress --no-record
    deps:
      - data/dataset
      - data/seeds/offline
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/seeds/online

  seeds_online_scratch:
    desc: the paper's setting, Double DQN from scratch at 500,000 steps, 3 seeds
    wdir: ..
    cmd: flock train --stage online --out data/seeds/online_scratch --seeds 3 --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/seeds/online_scratch

  seeds_cbc:
    desc: continuous BC (regression on a*_c), 5 seeds (each its own train/validation split, initial weights and order)
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/dataset_continuous --out data/seeds/cbc --seeds 5
      --no-progress --no-record
    deps:
      - data/dataset_continuous
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/seeds/cbc

  seeds_td3bc:
    desc: TD3+BC, 5 seeds, seed k from continuous BC seed k (the sampled velocities are part of the data)
    wdir: ..
    cmd: >-
      flock train --stage offline --algo td3bc --data data/dataset_continuous
      --init data/seeds/cbc/seed_{seed}/model.pt --out data/seeds/td3bc --seeds 5 --no-progress --no-record
    deps:
      - data/dataset_continuous
      - data/seeds/cbc
      - flock
    params:
      - env
      - td3
      - offline
      - evaluate
    outs:
      - data/seeds/td3bc

  seeds_td3:
    desc: TD3 fine-tuning (100,000 steps; the default, a policy set with margin 0.3 whose learning actor has no BC term), 5 seeds, seed k from TD3+BC seed k
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt
      --out data/seeds/td3 --seeds 5 --no-progress --no-record
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3

  scratch_dqn:
    desc: >-
      vanilla DQN (the target net picks and evaluates) from scratch at 500,000 steps, otherwise the
      paper's setting; one seed, scored on the evaluation worlds (moved here from the main pipeline)
    wdir: ..
    cmd:
      - flock train --stage online --algo dqn --out data/studies/online_scratch_dqn --no-progress
      - >-
        flock evaluate --policy data/studies/online_scratch_dqn/model.pt
        --json data/studies/online_scratch_dqn/evaluation.json --rrd data/studies/online_scratch_dqn/evaluation.rrd
    deps:
      - flock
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
      - data/studies/online_scratch_dqn

  scratch_ddpg:
    desc: >-
      DDPG (TD3 with twin critics, delayed actor updates and target smoothing off) from scratch at the
      paper's 500,000 steps, against Double DQN from scratch (data/online_scratch of the main pipeline);
      one seed, scored on the evaluation worlds (moved here from the main pipeline for its time)
    wdir: ..
    cmd:
      - flock train --stage online --algo ddpg --out data/studies/ddpg_scratch --no-progress
      - >-
        flock evaluate --policy data/studies/ddpg_scratch/model.pt
        --json data/studies/ddpg_scratch/evaluation.json --rrd data/studies/ddpg_scratch/evaluation.rrd
    deps:
      - flock
    params:
      - env
      - evaluate
      - td3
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
      - data/studies/ddpg_scratch

  seeds_report:
    desc: mean, IQM and 95% CI per stage, probabilities of improvement, learning curves with bands
    wdir: ..
    cmd: >-
      flock aggregate data/seeds --out data/seeds/report --compare td3bc:cbc --compare td3:td3bc --group bc
      --group offline --group online --group online_scratch --group cbc --group td3bc --group td3
    deps:
      - data/seeds/bc
      - data/seeds/offline
      - data/seeds/online
      - data/seeds/online_scratch
      - data/seeds/cbc
      - data/seeds/td3bc
      - data/seeds/td3
      - flock
    outs:
      - data/seeds/report

  # -- variable radii and memory (docs/spec.md, sections 8 and 9, the paper's third and second proposals) -----------------
  # Everything trains on worlds whose radii are drawn per episode (env.radii=per_episode) and is scored on
  # the grid of docs/spec.md, section 8. The question: does memory (DRQN) recover what the radii change, as the feed-forward
  # policy that observes them does? Run it all with   dvc repro studies/dvc.yaml:radii_report

  radii_dataset:
    desc: expert episodes whose radii are drawn per episode (docs/spec.md, section 8), labelled with a*
    wdir: ..
    cmd: >-
      flock generate --out data/radii/dataset --set env.radii=per_episode --no-progress
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/radii/dataset

  radii_bc:
    desc: feed-forward behaviour cloning on the variable-radii dataset
    wdir: ..
    cmd: >-
      flock train --stage bc --algo bc --data data/radii/dataset --out data/radii/bc --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - ddqn
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii/bc

  radii_offline:
    desc: feed-forward offline Double DQN (all nine actions per stored state) from its BC
    wdir: ..
    cmd: >-
      flock train --stage offline --algo ddqn --data data/radii/dataset --init data/radii/bc/model.pt
      --out data/radii/offline --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/bc
      - flock
    params:
      - env
      - ddqn
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii/offline

  radii_online:
    desc: feed-forward online fine-tuning from its offline checkpoint, replay seeded with the dataset
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --init data/radii/offline/model.pt --data data/radii/dataset
      --out data/radii/online --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/offline
      - flock
    params:
      - env
      - ddqn
      - drqn
      - online
      - evaluate
    outs:
      - data/radii/online

  radii_drqn_bc:
    desc: recurrent (DRQN, docs/spec.md, section 9) behaviour cloning on the variable-radii dataset
    wdir: ..
    cmd: >-
      flock train --stage bc --algo rbc --data data/radii/dataset --out data/radii/drqn_bc --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii/drqn_bc

  radii_drqn_offline:
    desc: recurrent (DRQN, docs/spec.md, section 9) offline Double DQN (all nine actions per stored state) from its BC
    wdir: ..
    cmd: >-
      flock train --stage offline --algo drqn --data data/radii/dataset --init data/radii/drqn_bc/model.pt
      --out data/radii/drqn_offline --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/drqn_bc
      - flock
    params:
      - env
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii/drqn_offline

  radii_drqn_online:
    desc: recurrent (DRQN, docs/spec.md, section 9) online fine-tuning from its offline checkpoint, replay seeded with the dataset
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --init data/radii/drqn_offline/model.pt --data data/radii/dataset
      --out data/radii/drqn_online --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/drqn_offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/radii/drqn_online

  radii_gru_bc:
    desc: recurrent behaviour cloning with a GRU in place of the LSTM (drqn.cell=gru)
    wdir: ..
    cmd: >-
      flock train --stage bc --algo rbc --data data/radii/dataset --out data/radii/gru_bc --set env.radii=per_episode --set drqn.cell=gru --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii/gru_bc

  radii_gru_offline:
    desc: offline DRQN with a GRU (all nine actions per stored step) from its BC
    wdir: ..
    cmd: >-
      flock train --stage offline --algo drqn --data data/radii/dataset --init data/radii/gru_bc/model.pt
      --out data/radii/gru_offline --set env.radii=per_episode --set drqn.cell=gru --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/gru_bc
      - flock
    params:
      - env
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii/gru_offline

  radii_gru_online:
    desc: online DRQN fine-tuning with a GRU from its offline checkpoint, replay seeded with the dataset
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --init data/radii/gru_offline/model.pt --data data/radii/dataset
      --out data/radii/gru_online --set env.radii=per_episode --set drqn.cell=gru --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/gru_offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/radii/gru_online

  radii_observe_bc:
    desc: feed-forward observing the radii (env.observe_radii, 13 inputs) behaviour cloning on the variable-radii dataset
    wdir: ..
    cmd: >-
      flock train --stage bc --algo bc --data data/radii/dataset --out data/radii/observe_bc --set env.radii=per_episode --set env.observe_radii=true --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - ddqn
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii/observe_bc

  radii_observe_offline:
    desc: feed-forward observing the radii (env.observe_radii, 13 inputs) offline Double DQN (all nine actions per stored state) from its BC
    wdir: ..
    cmd: >-
      flock train --stage offline --algo ddqn --data data/radii/dataset --init data/radii/observe_bc/model.pt
      --out data/radii/observe_offline --set env.radii=per_episode --set env.observe_radii=true --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/observe_bc
      - flock
    params:
      - env
      - ddqn
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii/observe_offline

  radii_observe_online:
    desc: feed-forward observing the radii (env.observe_radii, 13 inputs) online fine-tuning from its offline checkpoint, replay seeded with the dataset
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --init data/radii/observe_offline/model.pt --data data/radii/dataset
      --out data/radii/observe_online --set env.radii=per_episode --set env.observe_radii=true --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii/observe_offline
      - flock
    params:
      - env
      - ddqn
      - drqn
      - online
      - evaluate
    outs:
      - data/radii/observe_online

  radii_grid:
    desc: every policy on the radii grid of docs/spec.md, section 8 (each cell normalised by its own random and a*) and on per-episode radii
    wdir: ..
    cmd:
      - flock evaluate --policy data/radii/bc/model.pt --radii-grid --json data/radii/grid/bc.json
      - flock evaluate --policy data/radii/offline/model.pt --radii-grid --json data/radii/grid/offline.json
      - flock evaluate --policy data/radii/online/model.pt --radii-grid --json data/radii/grid/online.json
      - flock evaluate --policy data/radii/drqn_bc/model.pt --radii-grid --json data/radii/grid/drqn_bc.json
      - flock evaluate --policy data/radii/drqn_offline/model.pt --radii-grid --json data/radii/grid/drqn_offline.json
      - flock evaluate --policy data/radii/drqn_online/model.pt --radii-grid --json data/radii/grid/drqn_online.json
      - flock evaluate --policy data/radii/gru_bc/model.pt --radii-grid --json data/radii/grid/gru_bc.json
      - flock evaluate --policy data/radii/gru_offline/model.pt --radii-grid --json data/radii/grid/gru_offline.json
      - flock evaluate --policy data/radii/gru_online/model.pt --radii-grid --json data/radii/grid/gru_online.json
      - flock evaluate --policy data/radii/observe_bc/model.pt --radii-grid --json data/radii/grid/observe_bc.json --set env.observe_radii=true
      - flock evaluate --policy data/radii/observe_offline/model.pt --radii-grid --json data/radii/grid/observe_offline.json --set env.observe_radii=true
      - flock evaluate --policy data/radii/observe_online/model.pt --radii-grid --json data/radii/grid/observe_online.json --set env.observe_radii=true
      - flock evaluate --policy data/radii/bc/model.pt --json data/radii/grid/bc_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/offline/model.pt --json data/radii/grid/offline_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/online/model.pt --json data/radii/grid/online_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/drqn_bc/model.pt --json data/radii/grid/drqn_bc_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/drqn_offline/model.pt --json data/radii/grid/drqn_offline_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/drqn_online/model.pt --json data/radii/grid/drqn_online_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/gru_bc/model.pt --json data/radii/grid/gru_bc_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/gru_offline/model.pt --json data/radii/grid/gru_offline_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/gru_online/model.pt --json data/radii/grid/gru_online_per_episode.json --set env.radii=per_episode
      - flock evaluate --policy data/radii/observe_bc/model.pt --json data/radii/grid/observe_bc_per_episode.json --set env.radii=per_episode --set env.observe_radii=true
      - flock evaluate --policy data/radii/observe_offline/model.pt --json data/radii/grid/observe_offline_per_episode.json --set env.radii=per_episode --set env.observe_radii=true
      - flock evaluate --policy data/radii/observe_online/model.pt --json data/radii/grid/observe_online_per_episode.json --set env.radii=per_episode --set env.observe_radii=true
    deps:
      - data/radii/bc
      - data/radii/offline
      - data/radii/online
      - data/radii/drqn_bc
      - data/radii/drqn_offline
      - data/radii/drqn_online
      - data/radii/gru_bc
      - data/radii/gru_offline
      - data/radii/gru_online
      - data/radii/observe_bc
      - data/radii/observe_offline
      - data/radii/observe_online
      - flock
    params:
      - env
      - evaluate
    outs:
      - data/radii/grid

  radii_report:
    desc: the radii study's table (grid mean, worst cell, paper cell, isolated steps) and heatmaps
    wdir: ..
    cmd: >-
      flock report --radii --data data/radii --out data/radii/report
    deps:
      - data/radii/grid
      - flock
    outs:
      - data/radii/report

  # -- the radii study over training seeds (docs/spec.md, section 10): the two fine-tuned chains that answer the memory
  # question, three seeds each (seed k trains BC, offline and fine-tuning with seed k). Run it with
  #   dvc repro studies/dvc.yaml:radii_seeds_report

  radii_seeds_bc:
    desc: feed-forward behaviour cloning on the variable-radii dataset, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage bc --algo bc --seeds 0-2 --data data/radii/dataset --out data/radii_seeds/bc --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - ddqn
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii_seeds/bc

  radii_seeds_offline:
    desc: feed-forward offline from each seed's BC, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage offline --algo ddqn --seeds 0-2 --data data/radii/dataset --init data/radii_seeds/bc/seed_{seed}/model.pt
      --out data/radii_seeds/offline --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii_seeds/bc
      - flock
    params:
      - env
      - ddqn
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii_seeds/offline

  radii_seeds_online:
    desc: feed-forward fine-tuning from each seed's offline checkpoint, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --seeds 0-2 --data data/radii/dataset --init data/radii_seeds/offline/seed_{seed}/model.pt
      --out data/radii_seeds/online --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii_seeds/offline
      - flock
    params:
      - env
      - ddqn
      - drqn
      - online
      - evaluate
    outs:
      - data/radii_seeds/online

  radii_seeds_drqn_bc:
    desc: recurrent (DRQN) behaviour cloning on the variable-radii dataset, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage bc --algo rbc --seeds 0-2 --data data/radii/dataset --out data/radii_seeds/drqn_bc --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - drqn
      - bc
      - evaluate
    outs:
      - data/radii_seeds/drqn_bc

  radii_seeds_drqn_offline:
    desc: recurrent (DRQN) offline from each seed's BC, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage offline --algo drqn --seeds 0-2 --data data/radii/dataset --init data/radii_seeds/drqn_bc/seed_{seed}/model.pt
      --out data/radii_seeds/drqn_offline --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii_seeds/drqn_bc
      - flock
    params:
      - env
      - drqn
      - offline
      - evaluate
    outs:
      - data/radii_seeds/drqn_offline

  radii_seeds_drqn_online:
    desc: recurrent (DRQN) fine-tuning from each seed's offline checkpoint, seeds 0-2
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-2 --data data/radii/dataset --init data/radii_seeds/drqn_offline/seed_{seed}/model.pt
      --out data/radii_seeds/drqn_online --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/radii_seeds/drqn_offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/radii_seeds/drqn_online

  radii_seeds_grid:
    desc: each seed of both fine-tuned chains on the radii grid of docs/spec.md, section 8
    wdir: ..
    cmd:
      - flock evaluate --policy data/radii_seeds/online/seed_0/model.pt --radii-grid --json data/radii_seeds/grid/online/seed_0.json
      - flock evaluate --policy data/radii_seeds/online/seed_1/model.pt --radii-grid --json data/radii_seeds/grid/online/seed_1.json
      - flock evaluate --policy data/radii_seeds/online/seed_2/model.pt --radii-grid --json data/radii_seeds/grid/online/seed_2.json
      - flock evaluate --policy data/radii_seeds/drqn_online/seed_0/model.pt --radii-grid --json data/radii_seeds/grid/drqn_online/seed_0.json
      - flock evaluate --policy data/radii_seeds/drqn_online/seed_1/model.pt --radii-grid --json data/radii_seeds/grid/drqn_online/seed_1.json
      - flock evaluate --policy data/radii_seeds/drqn_online/seed_2/model.pt --radii-grid --json data/radii_seeds/grid/drqn_online/seed_2.json
    deps:
      - data/radii_seeds/online
      - data/radii_seeds/drqn_online
      - flock
    params:
      - env
      - evaluate
    outs:
      - data/radii_seeds/grid

  radii_seeds_report:
    desc: the memory answer over seeds (IQM, 95% interval, probability of improvement) and mean heatmaps
    wdir: ..
    cmd: >-
      flock report --radii --data data/radii_seeds --out data/radii_seeds/report
    deps:
      - data/radii_seeds/grid
      - flock
    outs:
      - data/radii_seeds/report

  # -- DRQN fine-tuning without unlearning (docs/finetuning.md): recurrent BC, offline DRQN and each fine-tuning
  # method over 5 seeds on the variable-radii dataset (seed k of a stage starts from seed k of the one before), every
  # policy scored on the radii grid of docs/spec.md, section 8. Run it with   dvc repro studies/dvc.yaml:finetune_drqn_report

  finetune_drqn_bc:
    desc: recurrent behaviour cloning (rbc) on the variable-radii dataset, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage bc --algo rbc --seeds 0-4 --data data/radii/dataset --out data/ft_drqn/bc --set
      env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - flock
    params:
      - env
      - cloning
      - drqn
      - bc
      - evaluate
    outs:
      - data/ft_drqn/bc

  finetune_drqn_offline:
    desc: offline DRQN from each seed's recurrent BC, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage offline --algo drqn --seeds 0-4 --data data/radii/dataset --init
      data/ft_drqn/bc/seed_{seed}/model.pt --out data/ft_drqn/offline --set env.radii=per_episode
      --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/ft_drqn/bc
      - flock
    params:
      - env
      - drqn
      - offline
      - evaluate
    outs:
      - data/ft_drqn/offline

  finetune_drqn_online:
    desc: DRQN fine-tuning, the default (drqn.finetune_method dataset, the dataset seeding the replay), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online --data data/radii/dataset --set env.radii=per_episode --no-progress
      --no-record
    deps:
      - data/radii/dataset
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online

  finetune_drqn_online_wsrl:
    desc: DRQN fine-tuning, WSRL (no dataset; 5,000 steps of the offline policy before the first update), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_wsrl --set drqn.finetune_method=wsrl --set env.radii=per_episode --no-progress
      --no-record
    deps:
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_wsrl

  finetune_drqn_online_wsrl_slow:
    desc: DRQN fine-tuning, WSRL at lr 3e-5, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_wsrl_slow --set drqn.finetune_method=wsrl --set drqn.finetune_lr=3e-5 --set
      env.radii=per_episode --no-progress --no-record
    deps:
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_wsrl_slow

  finetune_drqn_online_wsrl_greedy:
    desc: DRQN fine-tuning, WSRL with epsilon 0.01 and no CQL term, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_wsrl_greedy --set drqn.finetune_method=wsrl --set drqn.finetune_eps_start=0.01
      --set drqn.finetune_cql_alpha=0 --set env.radii=per_episode --no-progress --no-record
    deps:
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_wsrl_greedy

  finetune_drqn_online_calql:
    desc: DRQN fine-tuning, Cal-QL (as the default, the CQL term floored at each episode's Monte-Carlo returns), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_calql --data data/radii/dataset --set drqn.finetune_method=calql --set
      env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_calql

  finetune_drqn_online_slow:
    desc: DRQN fine-tuning, the default at lr 3e-5 (drqn.finetune_lr), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_slow --data data/radii/dataset --set drqn.finetune_lr=3e-5 --set
      env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_slow

  finetune_drqn_online_cql1:
    desc: DRQN fine-tuning, the default with the CQL weight at 1 (drqn.finetune_cql_alpha), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo drqn --seeds 0-4 --init data/ft_drqn/offline/seed_{seed}/model.pt
      --out data/ft_drqn/online_cql1 --data data/radii/dataset --set drqn.finetune_cql_alpha=1 --set
      env.radii=per_episode --no-progress --no-record
    deps:
      - data/radii/dataset
      - data/ft_drqn/offline
      - flock
    params:
      - env
      - drqn
      - online
      - evaluate
    outs:
      - data/ft_drqn/online_cql1

  finetune_drqn_grid:
    desc: every seed of offline DRQN and of each fine-tuning method on the radii grid of docs/spec.md, section 8
    wdir: ..
    cmd:
      - flock evaluate --policy data/ft_drqn/offline/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_offline/seed_0.json
      - flock evaluate --policy data/ft_drqn/offline/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_offline/seed_1.json
      - flock evaluate --policy data/ft_drqn/offline/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_offline/seed_2.json
      - flock evaluate --policy data/ft_drqn/offline/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_offline/seed_3.json
      - flock evaluate --policy data/ft_drqn/offline/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_offline/seed_4.json
      - flock evaluate --policy data/ft_drqn/online/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online/seed_0.json
      - flock evaluate --policy data/ft_drqn/online/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online/seed_1.json
      - flock evaluate --policy data/ft_drqn/online/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online/seed_2.json
      - flock evaluate --policy data/ft_drqn/online/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online/seed_3.json
      - flock evaluate --policy data/ft_drqn/online/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_wsrl/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_wsrl/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_wsrl/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_wsrl/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_wsrl/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_slow/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_slow/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_slow/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_slow/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_slow/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_slow/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_slow/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_slow/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_slow/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_slow/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_greedy/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_greedy/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_greedy/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_greedy/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_greedy/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_greedy/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_greedy/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_greedy/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_wsrl_greedy/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_wsrl_greedy/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_calql/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_calql/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_calql/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_calql/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_calql/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_calql/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_calql/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_calql/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_calql/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_calql/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_slow/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_slow/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_slow/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_slow/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_slow/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_slow/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_slow/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_slow/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_slow/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_slow/seed_4.json
      - flock evaluate --policy data/ft_drqn/online_cql1/seed_0/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_cql1/seed_0.json
      - flock evaluate --policy data/ft_drqn/online_cql1/seed_1/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_cql1/seed_1.json
      - flock evaluate --policy data/ft_drqn/online_cql1/seed_2/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_cql1/seed_2.json
      - flock evaluate --policy data/ft_drqn/online_cql1/seed_3/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_cql1/seed_3.json
      - flock evaluate --policy data/ft_drqn/online_cql1/seed_4/model.pt --radii-grid --json data/ft_drqn/grid/drqn_online_cql1/seed_4.json
    deps:
      - data/ft_drqn/offline
      - data/ft_drqn/online
      - data/ft_drqn/online_wsrl
      - data/ft_drqn/online_wsrl_slow
      - data/ft_drqn/online_wsrl_greedy
      - data/ft_drqn/online_calql
      - data/ft_drqn/online_slow
      - data/ft_drqn/online_cql1
      - flock
    params:
      - env
      - evaluate
    outs:
      - data/ft_drqn/grid

  finetune_drqn_report:
    desc: each DRQN fine-tuning method against offline DRQN over seeds (grid mean, IQM, 95% interval, P(fine-tuned > offline))
    wdir: ..
    cmd: >-
      flock report --radii --data data/ft_drqn --out data/ft_drqn/report
    deps:
      - data/ft_drqn/grid
      - flock
    outs:
      - data/ft_drqn/report

  # -- DAgger with the expert on demand (docs/spec.md, section 12; docs/dagger.md): 20 rounds of 50 episodes each,
  # the last policy scored on the 1000 evaluation worlds. Run it with   dvc repro studies/dvc.yaml:dagger_cbc_report

  dagger:
    desc: discrete DAgger, Table 2's network cloned on the states it visits, labelled with a*
    wdir: ..
    cmd: flock train --stage dagger --out data/dagger/bc --no-progress
    deps:
      - flock
    params:
      - env
      - generate
      - evaluate
      - bc
      - cloning
      - ddqn
      - dagger
    outs:
      - data/dagger/bc

  dagger_cbc:
    desc: continuous DAgger, the TD3 actor cloned on the states it visits, labelled with a*_c, 20 rounds, seeds 0-4
    wdir: ..
    cmd: flock train --stage dagger --algo cbc --seeds 0-4 --out data/dagger/study_c/dagger_cbc_50k --no-progress
    deps:
      - flock
    params:
      - env
      - evaluate
      - bc
      - cloning
      - td3
      - dagger
    outs:
      - data/dagger/study_c/dagger_cbc_50k

  dagger_cbc_bc:
    desc: continuous BC on the main job's continuous dataset (50,000 labels), seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --seeds 0-4 --data data/dataset_continuous --out data/dagger/study_c/cbc_50k
      --no-progress --no-record
    deps:
      - data/dataset_continuous
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/dagger/study_c/cbc_50k

  dagger_cbc_report:
    desc: continuous DAgger against continuous BC at 50,000 labels, over seeds
    wdir: ..
    cmd: flock aggregate data/dagger/study_c --out data/dagger/report_c --compare dagger_cbc_50k:cbc_50k
    deps:
      - data/dagger/study_c/dagger_cbc_50k
      - data/dagger/study_c/cbc_50k
      - flock
    outs:
      - data/dagger/report_c

  # -- DAgger against behaviour cloning at the same number of expert labels (docs/dagger.md), 5 seeds each:
  # one 40-round DAgger run per seed scored after rounds 3, 9, 19 and 39 (10k, 25k, 50k, 100k labels), and BC
  # on datasets of the main job's kind with as many labels. Run it with   dvc repro studies/dvc.yaml:dagger_report

  dagger_seeds:
    desc: discrete DAgger, 40 rounds (100,000 labels), seeds 0-4, each round's policy kept
    wdir: ..
    cmd: flock train --stage dagger --seeds 0-4 --out data/dagger/seeds --set dagger.rounds=40 --no-progress
    deps:
      - flock
    params:
      - env
      - evaluate
      - bc
      - cloning
      - ddqn
      - dagger
    outs:
      - data/dagger/seeds

  dagger_bc_data:
    desc: datasets of the main job's kind (30% random actions) with 10k, 25k and 100k labels (50k is data/dataset)
    wdir: ..
    cmd:
      - flock generate --episodes 200 --out data/dagger/bc_data/labels_10k --no-progress --no-record
      - flock generate --episodes 500 --out data/dagger/bc_data/labels_25k --no-progress --no-record
      - flock generate --episodes 2000 --out data/dagger/bc_data/labels_100k --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/dagger/bc_data

  dagger_bc_10k:
    desc: behaviour cloning on 10,000 labels of the main job's kind, seeds 0-4
    wdir: ..
    cmd: flock train --stage bc --seeds 0-4 --data data/dagger/bc_data/labels_10k --out data/dagger/study/bc_10k --no-progress --no-record
    deps:
      - data/dagger/bc_data
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/dagger/study/bc_10k

  dagger_bc_25k:
    desc: behaviour cloning on 25,000 labels of the main job's kind, seeds 0-4
    wdir: ..
    cmd: flock train --stage bc --seeds 0-4 --data data/dagger/bc_data/labels_25k --out data/dagger/study/bc_25k --no-progress --no-record
    deps:
      - data/dagger/bc_data
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/dagger/study/bc_25k

  dagger_bc_50k:
    desc: behaviour cloning on 50,000 labels of the main job's kind, seeds 0-4
    wdir: ..
    cmd: flock train --stage bc --seeds 0-4 --data data/dataset --out data/dagger/study/bc_50k --no-progress --no-record
    deps:
      - data/dataset
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/dagger/study/bc_50k

  dagger_bc_100k:
    desc: behaviour cloning on 100,000 labels of the main job's kind, seeds 0-4
    wdir: ..
    cmd: flock train --stage bc --seeds 0-4 --data data/dagger/bc_data/labels_100k --out data/dagger/study/bc_100k --no-progress --no-record
    deps:
      - data/dagger/bc_data
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/dagger/study/bc_100k

  dagger_scores:
    desc: each DAgger seed's policy after 10k, 25k, 50k and 100k labels on the 1000 evaluation worlds
    wdir: ..
    cmd:
      - flock evaluate --policy data/dagger/seeds/seed_0/round_03/bc/model.pt --json data/dagger/study/dagger_10k/seed_0/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_1/round_03/bc/model.pt --json data/dagger/study/dagger_10k/seed_1/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_2/round_03/bc/model.pt --json data/dagger/study/dagger_10k/seed_2/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_3/round_03/bc/model.pt --json data/dagger/study/dagger_10k/seed_3/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_4/round_03/bc/model.pt --json data/dagger/study/dagger_10k/seed_4/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_0/round_09/bc/model.pt --json data/dagger/study/dagger_25k/seed_0/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_1/round_09/bc/model.pt --json data/dagger/study/dagger_25k/seed_1/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_2/round_09/bc/model.pt --json data/dagger/study/dagger_25k/seed_2/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_3/round_09/bc/model.pt --json data/dagger/study/dagger_25k/seed_3/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_4/round_09/bc/model.pt --json data/dagger/study/dagger_25k/seed_4/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_0/round_19/bc/model.pt --json data/dagger/study/dagger_50k/seed_0/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_1/round_19/bc/model.pt --json data/dagger/study/dagger_50k/seed_1/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_2/round_19/bc/model.pt --json data/dagger/study/dagger_50k/seed_2/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_3/round_19/bc/model.pt --json data/dagger/study/dagger_50k/seed_3/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_4/round_19/bc/model.pt --json data/dagger/study/dagger_50k/seed_4/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_0/round_39/bc/model.pt --json data/dagger/study/dagger_100k/seed_0/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_1/round_39/bc/model.pt --json data/dagger/study/dagger_100k/seed_1/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_2/round_39/bc/model.pt --json data/dagger/study/dagger_100k/seed_2/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_3/round_39/bc/model.pt --json data/dagger/study/dagger_100k/seed_3/evaluation.json
      - flock evaluate --policy data/dagger/seeds/seed_4/round_39/bc/model.pt --json data/dagger/study/dagger_100k/seed_4/evaluation.json
    deps:
      - data/dagger/seeds
      - flock
    params:
      - env
      - evaluate
    outs:
      - data/dagger/study/dagger_10k
      - data/dagger/study/dagger_25k
      - data/dagger/study/dagger_50k
      - data/dagger/study/dagger_100k

  dagger_report:
    desc: DAgger against BC at the same labels, IQM with 95% intervals and the probability of improvement
    wdir: ..
    cmd: flock aggregate data/dagger/study --out data/dagger/report --compare dagger_10k:bc_10k --compare dagger_25k:bc_25k --compare dagger_50k:bc_50k --compare dagger_100k:bc_100k
    deps:
      - data/dagger/study/bc_10k
      - data/dagger/study/bc_25k
      - data/dagger/study/bc_50k
      - data/dagger/study/bc_100k
      - data/dagger/study/dagger_10k
      - data/dagger/study/dagger_25k
      - data/dagger/study/dagger_50k
      - data/dagger/study/dagger_100k
      - flock
    outs:
      - data/dagger/report

  # The reward study (docs/rewards.md): each training reward from scratch, 150,000 steps, seeds 0-4,
  # scored on the world's reward and flock metrics. Double DQN decays epsilon over half the run, as the paper's
  # 250,000 of 500,000.
  reward_ddqn_paper:
    desc: Double DQN from scratch on the paper's reward (w_f 1, w_g 1), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --seeds 0-4 --out data/rewards/study/ddqn_paper --no-progress
      --set online.steps=150000 --set ddqn.eps_decay_steps=75000
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - ddqn
    outs:
      - data/rewards/study/ddqn_paper

  reward_ddqn_wf:
    desc: Double DQN from scratch on eps_f only (reward.w_g 0), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --seeds 0-4 --out data/rewards/study/ddqn_wf --no-progress
      --set online.steps=150000 --set ddqn.eps_decay_steps=75000 --set reward.w_g=0
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - ddqn
    outs:
      - data/rewards/study/ddqn_wf

  reward_ddqn_wg:
    desc: Double DQN from scratch on eps_g only (reward.w_f 0), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --seeds 0-4 --out data/rewards/study/ddqn_wg --no-progress
      --set online.steps=150000 --set ddqn.eps_decay_steps=75000 --set reward.w_f=0
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - ddqn
    outs:
      - data/rewards/study/ddqn_wg

  reward_ddqn_flocking:
    desc: Double DQN from scratch on the expert-free flocking reward, 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddqn --seeds 0-4 --out data/rewards/study/ddqn_flocking --no-progress
      --set online.steps=150000 --set ddqn.eps_decay_steps=75000 --set reward.kind=flocking
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - ddqn
    outs:
      - data/rewards/study/ddqn_flocking

  reward_ddpg_paper:
    desc: DDPG from scratch on the paper's reward (w_f 1, w_g 1), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddpg --seeds 0-4 --out data/rewards/study/ddpg_paper --no-progress
      --set online.steps=150000
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - td3
    outs:
      - data/rewards/study/ddpg_paper

  reward_ddpg_wf:
    desc: DDPG from scratch on eps_f only (reward.w_g 0), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddpg --seeds 0-4 --out data/rewards/study/ddpg_wf --no-progress
      --set online.steps=150000 --set reward.w_g=0
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - td3
    outs:
      - data/rewards/study/ddpg_wf

  reward_ddpg_wg:
    desc: DDPG from scratch on eps_g only (reward.w_f 0), 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddpg --seeds 0-4 --out data/rewards/study/ddpg_wg --no-progress
      --set online.steps=150000 --set reward.w_f=0
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - td3
    outs:
      - data/rewards/study/ddpg_wg

  reward_ddpg_flocking:
    desc: DDPG from scratch on the expert-free flocking reward, 150,000 steps, seeds 0-4
    wdir: ..
    cmd: >-
      flock train --stage online --algo ddpg --seeds 0-4 --out data/rewards/study/ddpg_flocking --no-progress
      --set online.steps=150000 --set reward.kind=flocking
    deps:
      - flock
    params:
      - env
      - reward
      - evaluate
      - online
      - td3
    outs:
      - data/rewards/study/ddpg_flocking

  reward_report:
    desc: every training reward's score and flock metrics over seeds, each against the paper's reward
    wdir: ..
    cmd: flock aggregate data/rewards/study --out data/rewards/report --compare ddqn_wf:ddqn_paper --compare ddqn_wg:ddqn_paper --compare ddqn_flocking:ddqn_paper --compare ddpg_wf:ddpg_paper --compare ddpg_wg:ddpg_paper --compare ddpg_flocking:ddpg_paper --compare ddqn_wg:ddqn_wf --compare ddpg_wg:ddpg_wf --compare ddqn_flocking:ddqn_wg --compare ddpg_flocking:ddpg_wg
    deps:
      - data/rewards/study/ddqn_paper
      - data/rewards/study/ddqn_wf
      - data/rewards/study/ddqn_wg
      - data/rewards/study/ddqn_flocking
      - data/rewards/study/ddpg_paper
      - data/rewards/study/ddpg_wf
      - data/rewards/study/ddpg_wg
      - data/rewards/study/ddpg_flocking
      - flock
    outs:
      - data/rewards/report

  # Fine-tuning TD3 from TD3+BC without unlearning (docs/finetuning.md): each method over 5 seeds, seed k
  # from TD3+BC seed k, 100,000 steps, against seeds_td3 (the default) and the TD3+BC start.
  finetune_td3_rlpd:
    desc: TD3 fine-tuning, RLPD (the dataset in the replay, half of every minibatch), no warm-up, no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --data
      data/dataset_continuous --out data/seeds/td3_rlpd --seeds 5 --no-progress --no-record --set
      td3.finetune_method=dataset --set td3.finetune_critic_warmup=0 --set td3.finetune_bc_weight=0
    deps:
      - data/dataset_continuous
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_rlpd

  finetune_td3_critic_warmup:
    desc: TD3 fine-tuning, RLPD with the critics warmed up on the start actor for 5,000 updates; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --data
      data/dataset_continuous --out data/seeds/td3_critic_warmup --seeds 5 --no-progress --no-record --set
      td3.finetune_method=dataset --set td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=0
    deps:
      - data/dataset_continuous
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_critic_warmup

  finetune_td3_bc_kept:
    desc: TD3 fine-tuning, RLPD with TD3+BC's actor loss kept at five times its weight (td3.finetune_bc_weight 5); 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --data
      data/dataset_continuous --out data/seeds/td3_bc_kept --seeds 5 --no-progress --no-record --set
      td3.finetune_method=dataset --set td3.finetune_critic_warmup=0 --set td3.finetune_bc_weight=5
    deps:
      - data/dataset_continuous
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_bc_kept

  finetune_td3_wsrl:
    desc: TD3 fine-tuning, WSRL (no offline data; the first 5,000 steps act with the start actor before any update), no warm-up, no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=0 --set td3.finetune_bc_weight=0
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl

  finetune_td3_wsrl_warmup:
    desc: TD3 fine-tuning, WSRL then the critics warmed up on the start actor for 5,000 updates, no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_warmup --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=0
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_warmup

  finetune_td3_wsrl_long:
    desc: TD3 fine-tuning, WSRL with 20,000 steps of the start actor and 20,000 critic warm-up updates, no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_long --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=20000 --set td3.finetune_bc_weight=0 --set td3.wsrl_steps=20000
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_long

  finetune_td3_wsrl_slow:
    desc: TD3 fine-tuning, WSRL with its critic warm-up, the actor at a tenth of the learning rate (td3.finetune_actor_lr 1e-5), no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_slow --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=0 --set td3.finetune_actor_lr=1e-5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_slow

  finetune_td3_wsrl_bc20:
    desc: TD3 fine-tuning, WSRL with its critic warm-up, and TD3+BC's actor loss kept at weight 20; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_bc20 --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=20
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_bc20

  finetune_td3_wsrl_bc20_anneal:
    desc: TD3 fine-tuning, WSRL with its critic warm-up, TD3+BC's actor loss from weight 20 annealed to 0 over the run's 45,000 actor updates; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_bc20_anneal --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=20 --set td3.bc_anneal=45000
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_bc20_anneal

  finetune_td3_wsrl_bc_slow:
    desc: TD3 fine-tuning, WSRL with its critic warm-up, TD3+BC's actor loss kept at weight 5 and the actor at learning rate 1e-5; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_bc_slow --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set
      td3.finetune_critic_warmup=5000 --set td3.finetune_bc_weight=5 --set td3.finetune_actor_lr=1e-5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_bc_slow

  finetune_td3_gamma99:
    desc: TD3 fine-tuning, the earlier default (WSRL, critic warm-up, BC term 5) with the discount at 0.99 (td3.gamma); 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_gamma99 --seeds 5 --no-progress --no-record --set td3.gamma=0.99 --set td3.finetune_method=wsrl --set td3.finetune_bc_weight=5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_gamma99

  finetune_td3_pex:
    desc: TD3 fine-tuning as a policy set (PEX) - the TD3+BC start kept frozen beside the learning actor, the critics choosing - with the default's warm-ups and BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex --seeds 5 --no-progress --no-record --set td3.finetune_method=pex --set
      td3.finetune_bc_weight=5 --set td3.pex_margin=0
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex

  finetune_td3_pex_free:
    desc: TD3 fine-tuning as a policy set (PEX) whose learning actor has no BC term; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex_free --seeds 5 --no-progress --no-record --set td3.finetune_method=pex --set
      td3.finetune_bc_weight=0 --set td3.pex_margin=0
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex_free

  finetune_td3_pex_m01:
    desc: TD3 fine-tuning as a policy set (PEX) whose learning actor has no BC term, the learned velocity taken where its value beats the start's by more than 0.1; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex_m01 --seeds 5 --no-progress --no-record --set td3.finetune_method=pex --set
      td3.finetune_bc_weight=0 --set td3.pex_margin=0.1
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex_m01

  finetune_td3_pex_m05:
    desc: TD3 fine-tuning as a policy set (PEX) whose learning actor has no BC term, the learned velocity taken where its value beats the start's by more than 0.5; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex_m05 --seeds 5 --no-progress --no-record --set td3.finetune_method=pex --set
      td3.finetune_bc_weight=0 --set td3.pex_margin=0.5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex_m05

  finetune_td3_pex_m02:
    desc: TD3 fine-tuning as a policy set (PEX) whose learning actor has no BC term, the learned velocity taken where its value beats the start's by more than 0.2; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex_m02 --seeds 5 --no-progress --no-record --set td3.finetune_method=pex --set
      td3.finetune_bc_weight=0 --set td3.pex_margin=0.2
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex_m02

  finetune_td3_pex_bc5:
    desc: TD3 fine-tuning, the default policy set (margin 0.3) with TD3+BC's actor loss kept at weight 5 on its learning actor; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_pex_bc5 --seeds 5 --no-progress --no-record --set td3.finetune_bc_weight=5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_pex_bc5

  finetune_td3_wsrl_bc5:
    desc: TD3 fine-tuning, the earlier default - WSRL with its critic warm-up, and TD3+BC's actor loss kept at weight 5; 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/seeds/td3bc/seed_{seed}/model.pt --out
      data/seeds/td3_wsrl_bc5 --seeds 5 --no-progress --no-record --set td3.finetune_method=wsrl --set td3.finetune_bc_weight=5
    deps:
      - data/seeds/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/seeds/td3_wsrl_bc5

  # The default against the earlier one on five seeds that chose neither (seeds 5-9, from their own
  # continuous BC and TD3+BC): the check on the choice the 5 seeds above made.

  fresh_cbc:
    desc: continuous BC, seeds 5-9
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/dataset_continuous --out data/confirm/cbc --seeds 5-9
      --no-progress --no-record
    deps:
      - data/dataset_continuous
      - flock
    params:
      - env
      - cloning
      - bc
      - td3
      - evaluate
    outs:
      - data/confirm/cbc

  fresh_td3bc:
    desc: TD3+BC, seeds 5-9, seed k from continuous BC seed k
    wdir: ..
    cmd: >-
      flock train --stage offline --algo td3bc --data data/dataset_continuous
      --init data/confirm/cbc/seed_{seed}/model.pt --out data/confirm/td3bc --seeds 5-9 --no-progress --no-record
    deps:
      - data/dataset_continuous
      - data/confirm/cbc
      - flock
    params:
      - env
      - reward
      - td3
      - offline
      - evaluate
    outs:
      - data/confirm/td3bc

  fresh_td3:
    desc: TD3 fine-tuning, the default (a policy set, margin 0.3), seeds 5-9
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/confirm/td3bc/seed_{seed}/model.pt --out data/confirm/td3
      --seeds 5-9 --no-progress --no-record
    deps:
      - data/confirm/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/confirm/td3

  fresh_td3_wsrl_bc5:
    desc: TD3 fine-tuning, the earlier default (WSRL, critic warm-up, BC term 5), seeds 5-9
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/confirm/td3bc/seed_{seed}/model.pt --out
      data/confirm/td3_wsrl_bc5 --seeds 5-9 --no-progress --no-record --set td3.finetune_method=wsrl --set td3.finetune_bc_weight=5
    deps:
      - data/confirm/td3bc
      - flock
    params:
      - env
      - reward
      - td3
      - evaluate
      - online
    outs:
      - data/confirm/td3_wsrl_bc5

  finetune_report:
    desc: each fine-tuning method over seeds against its TD3+BC start, the default and the earlier default; the default against the earlier one on fresh seeds; the curves
    wdir: ..
    cmd:
      - >-
        flock aggregate data/seeds --out data/finetune/report --compare td3:td3bc --compare td3_wsrl_bc5:td3bc
        --compare td3_wsrl_bc5:td3 --compare td3_rlpd:td3bc --compare td3_rlpd:td3 --compare td3_rlpd:td3_wsrl_bc5
        --compare td3_wsrl:td3bc --compare td3_wsrl:td3 --compare td3_wsrl:td3_wsrl_bc5 --compare
        td3_critic_warmup:td3bc --compare td3_critic_warmup:td3 --compare td3_critic_warmup:td3_wsrl_bc5 --compare
        td3_bc_kept:td3bc --compare td3_bc_kept:td3 --compare td3_bc_kept:td3_wsrl_bc5 --compare
        td3_wsrl_warmup:td3bc --compare td3_wsrl_warmup:td3 --compare td3_wsrl_warmup:td3_wsrl_bc5 --compare
        td3_wsrl_long:td3bc --compare td3_wsrl_long:td3 --compare td3_wsrl_long:td3_wsrl_bc5 --compare
        td3_wsrl_slow:td3bc --compare td3_wsrl_slow:td3 --compare td3_wsrl_slow:td3_wsrl_bc5 --compare
        td3_wsrl_bc20:td3bc --compare td3_wsrl_bc20:td3 --compare td3_wsrl_bc20:td3_wsrl_bc5 --compare
        td3_wsrl_bc_slow:td3bc --compare td3_wsrl_bc_slow:td3 --compare td3_wsrl_bc_slow:td3_wsrl_bc5 --compare
        td3_gamma99:td3bc --compare td3_gamma99:td3 --compare td3_gamma99:td3_wsrl_bc5 --compare
        td3_wsrl_bc20_anneal:td3bc --compare td3_wsrl_bc20_anneal:td3 --compare td3_wsrl_bc20_anneal:td3_wsrl_bc5
        --compare td3_pex:td3bc --compare td3_pex:td3 --compare td3_pex:td3_wsrl_bc5 --compare td3_pex_free:td3bc
        --compare td3_pex_free:td3 --compare td3_pex_free:td3_wsrl_bc5 --compare td3_pex_m01:td3bc --compare
        td3_pex_m01:td3 --compare td3_pex_m01:td3_wsrl_bc5 --compare td3_pex_m02:td3bc --compare td3_pex_m02:td3
        --compare td3_pex_m02:td3_wsrl_bc5 --compare td3_pex_m05:td3bc --compare td3_pex_m05:td3 --compare
        td3_pex_m05:td3_wsrl_bc5 --compare td3_pex_bc5:td3bc --compare td3_pex_bc5:td3 --compare td3_pex_bc5:td3_wsrl_bc5
        --compare td3_wsrl_bc20_anneal:td3_wsrl_bc20
      - >-
        python benchmarks/finetune_split.py data/seeds/td3 data/seeds/td3_wsrl_bc5 data/seeds/td3_rlpd
        data/seeds/td3_wsrl data/seeds/td3_critic_warmup data/seeds/td3_bc_kept data/seeds/td3_wsrl_warmup
        data/seeds/td3_wsrl_long data/seeds/td3_wsrl_slow data/seeds/td3_wsrl_bc20 data/seeds/td3_wsrl_bc_slow
        data/seeds/td3_gamma99 data/seeds/td3_wsrl_bc20_anneal data/seeds/td3_pex data/seeds/td3_pex_free
        data/seeds/td3_pex_m01 data/seeds/td3_pex_m02 data/seeds/td3_pex_m05 data/seeds/td3_pex_bc5 --start data/seeds/td3bc --json
        data/finetune/report/split.json
      - >-
        flock aggregate data/confirm --out data/finetune/fresh --compare td3:td3bc --compare td3_wsrl_bc5:td3bc
        --compare td3:td3_wsrl_bc5
      - >-
        python benchmarks/finetune_split.py data/confirm/td3 data/confirm/td3_wsrl_bc5 --start data/confirm/td3bc
        --json data/finetune/fresh/split.json
      - >-
        flock aggregate data/seeds --out data/finetune/curves --group td3_rlpd="RLPD (the first default)"
        --group td3_wsrl=WSRL --group td3_wsrl_bc5="WSRL, critic warm-up, BC term at weight 5 (the earlier default)"
        --group td3_wsrl_bc20="the same, BC term at weight 20" --group td3_pex_free="policy set, margin 0"
        --group td3="policy set, margin 0.3 (the default)"
      - >-
        flock aggregate data/seeds --out data/finetune/discrete --group offline --group online
    deps:
      - data/seeds/td3bc
      - data/seeds/offline
      - data/seeds/online
      - data/seeds/td3
      - data/seeds/td3_wsrl_bc5
      - data/seeds/td3_rlpd
      - data/seeds/td3_wsrl
      - data/seeds/td3_critic_warmup
      - data/seeds/td3_bc_kept
      - data/seeds/td3_wsrl_warmup
      - data/seeds/td3_wsrl_long
      - data/seeds/td3_wsrl_slow
      - data/seeds/td3_wsrl_bc20
      - data/seeds/td3_wsrl_bc_slow
      - data/seeds/td3_gamma99
      - data/seeds/td3_wsrl_bc20_anneal
      - data/seeds/td3_pex
      - data/seeds/td3_pex_free
      - data/seeds/td3_pex_m01
      - data/seeds/td3_pex_m02
      - data/seeds/td3_pex_m05
      - data/seeds/td3_pex_bc5
      - data/confirm/td3bc
      - data/confirm/td3
      - data/confirm/td3_wsrl_bc5
      - benchmarks/finetune_split.py
      - flock
    outs:
      - data/finetune/report
      - data/finetune/fresh
      - data/finetune/curves
      - data/finetune/discrete

  # The flock study (docs/many_learners.md, "Learning as a flock"): each algorithm trained with k learners in
  # every world, k in {1, 3, 10}, on datasets of as many learner-steps as the main ones (1000 worlds of one
  # learner, 333 of 3, 100 of 10), then every seed deployed as 10 learners. k = 1 is the seed study above.

  flock_data_k3:
    desc: the discrete dataset with 3 learners in each of 333 worlds (999 learner-episodes)
    wdir: ..
    cmd: >-
      flock generate --learners 3 --set generate.episodes=333 --out data/flock/data_k3
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/data_k3

  flock_cdata_k3:
    desc: the continuous dataset with 3 learners in each of 333 worlds (999 learner-episodes)
    wdir: ..
    cmd: >-
      flock generate --learners 3 --actions continuous --set generate.episodes=333 --out data/flock/cdata_k3
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/cdata_k3

  flock_bc_k3:
    desc: behaviour cloning on the 3-learner dataset, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --data data/flock/data_k3 --out data/flock/bc_k3 --seeds 5 --set env.learners=3
      --no-progress --no-record
    deps:
      - data/flock/data_k3
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/flock/bc_k3

  flock_offline_k3:
    desc: offline Double DQN on the 3-learner dataset, 5 seeds, seed s from BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --data data/flock/data_k3 --init data/flock/bc_k3/seed_{seed}/model.pt
      --out data/flock/offline_k3 --seeds 5 --set env.learners=3 --no-progress --no-record
    deps:
      - data/flock/data_k3
      - data/flock/bc_k3
      - flock
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/flock/offline_k3

  flock_online_k3:
    desc: online Double DQN fine-tuning with 3 learners in each world (100,000 learner-steps), 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --init data/flock/offline_k3/seed_{seed}/model.pt --data data/flock/data_k3
      --out data/flock/online_k3 --seeds 5 --set env.learners=3 --no-progress --no-record
    deps:
      - data/flock/data_k3
      - data/flock/offline_k3
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/flock/online_k3

  flock_cbc_k3:
    desc: continuous BC on the 3-learner dataset, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/flock/cdata_k3 --out data/flock/cbc_k3 --seeds 5 --set env.learners=3
      --no-progress --no-record
    deps:
      - data/flock/cdata_k3
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/flock/cbc_k3

  flock_td3bc_k3:
    desc: TD3+BC on the 3-learner dataset, 3 seeds, seed s from continuous BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --algo td3bc --data data/flock/cdata_k3 --init data/flock/cbc_k3/seed_{seed}/model.pt
      --out data/flock/td3bc_k3 --seeds 3 --set env.learners=3 --no-progress --no-record
    deps:
      - data/flock/cdata_k3
      - data/flock/cbc_k3
      - flock
    params:
      - env
      - td3
      - offline
      - evaluate
    outs:
      - data/flock/td3bc_k3

  flock_td3_k3:
    desc: TD3 fine-tuning (the default, WSRL) with 3 learners in each world, 3 seeds, seed s from TD3+BC seed s
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/flock/td3bc_k3/seed_{seed}/model.pt
      --out data/flock/td3_k3 --seeds 3 --set env.learners=3 --no-progress --no-record --set td3.finetune_method=wsrl --set td3.finetune_bc_weight=5
    deps:
      - data/flock/td3bc_k3
      - flock
    params:
      - env
      - td3
      - evaluate
      - online
    outs:
      - data/flock/td3_k3

  flock_data_k10:
    desc: the discrete dataset with 10 learners in each of 100 worlds (1000 learner-episodes)
    wdir: ..
    cmd: >-
      flock generate --learners 10 --set generate.episodes=100 --out data/flock/data_k10
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/data_k10

  flock_cdata_k10:
    desc: the continuous dataset with 10 learners in each of 100 worlds (1000 learner-episodes)
    wdir: ..
    cmd: >-
      flock generate --learners 10 --actions continuous --set generate.episodes=100 --out data/flock/cdata_k10
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/cdata_k10

  flock_bc_k10:
    desc: behaviour cloning on the 10-learner dataset, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --data data/flock/data_k10 --out data/flock/bc_k10 --seeds 5 --set env.learners=10
      --no-progress --no-record
    deps:
      - data/flock/data_k10
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/flock/bc_k10

  flock_offline_k10:
    desc: offline Double DQN on the 10-learner dataset, 5 seeds, seed s from BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --data data/flock/data_k10 --init data/flock/bc_k10/seed_{seed}/model.pt
      --out data/flock/offline_k10 --seeds 5 --set env.learners=10 --no-progress --no-record
    deps:
      - data/flock/data_k10
      - data/flock/bc_k10
      - flock
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/flock/offline_k10

  flock_online_k10:
    desc: online Double DQN fine-tuning with 10 learners in each world (100,000 learner-steps), 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --init data/flock/offline_k10/seed_{seed}/model.pt --data data/flock/data_k10
      --out data/flock/online_k10 --seeds 5 --set env.learners=10 --no-progress --no-record
    deps:
      - data/flock/data_k10
      - data/flock/offline_k10
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/flock/online_k10

  flock_onlinews_k10:
    desc: online Double DQN fine-tuning with 10 learners at one update per world-step (ddqn.train_freq 10), 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --init data/flock/offline_k10/seed_{seed}/model.pt --data data/flock/data_k10
      --out data/flock/onlinews_k10 --seeds 5 --set env.learners=10 --set ddqn.train_freq=10 --no-progress --no-record
    deps:
      - data/flock/data_k10
      - data/flock/offline_k10
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/flock/onlinews_k10

  flock_cbc_k10:
    desc: continuous BC on the 10-learner dataset, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/flock/cdata_k10 --out data/flock/cbc_k10 --seeds 5 --set env.learners=10
      --no-progress --no-record
    deps:
      - data/flock/cdata_k10
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/flock/cbc_k10

  flock_td3bc_k10:
    desc: TD3+BC on the 10-learner dataset, 3 seeds, seed s from continuous BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --algo td3bc --data data/flock/cdata_k10 --init data/flock/cbc_k10/seed_{seed}/model.pt
      --out data/flock/td3bc_k10 --seeds 3 --set env.learners=10 --no-progress --no-record
    deps:
      - data/flock/cdata_k10
      - data/flock/cbc_k10
      - flock
    params:
      - env
      - td3
      - offline
      - evaluate
    outs:
      - data/flock/td3bc_k10

  flock_td3_k10:
    desc: TD3 fine-tuning (the default, WSRL) with 10 learners in each world, 3 seeds, seed s from TD3+BC seed s
    wdir: ..
    cmd: >-
      flock train --stage online --algo td3 --init data/flock/td3bc_k10/seed_{seed}/model.pt
      --out data/flock/td3_k10 --seeds 3 --set env.learners=10 --no-progress --no-record --set td3.finetune_method=wsrl --set td3.finetune_bc_weight=5
    deps:
      - data/flock/td3bc_k10
      - flock
    params:
      - env
      - td3
      - evaluate
      - online
    outs:
      - data/flock/td3_k10

  flock_data_k10_x10:
    desc: the discrete dataset with 10 learners in each of 1000 worlds (as many worlds as the main dataset, ten times its learner-steps)
    wdir: ..
    cmd: >-
      flock generate --learners 10 --set generate.episodes=1000 --out data/flock/data_k10_x10
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/data_k10_x10

  flock_cdata_k10_x10:
    desc: the continuous dataset with 10 learners in each of 1000 worlds
    wdir: ..
    cmd: >-
      flock generate --learners 10 --actions continuous --set generate.episodes=1000 --out data/flock/cdata_k10_x10
      --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/cdata_k10_x10

  flock_bc_k10_x10:
    desc: behaviour cloning on the 10-learner dataset of 1000 worlds, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --data data/flock/data_k10_x10 --out data/flock/bc_k10_x10 --seeds 5 --set env.learners=10
      --no-progress --no-record
    deps:
      - data/flock/data_k10_x10
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/flock/bc_k10_x10

  flock_offline_k10_x10:
    desc: offline Double DQN on the 10-learner dataset of 1000 worlds, 5 seeds, seed s from BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --data data/flock/data_k10_x10 --init data/flock/bc_k10_x10/seed_{seed}/model.pt
      --out data/flock/offline_k10_x10 --seeds 5 --set env.learners=10 --no-progress --no-record
    deps:
      - data/flock/data_k10_x10
      - data/flock/bc_k10_x10
      - flock
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/flock/offline_k10_x10

  flock_online_k10_x10:
    desc: online Double DQN fine-tuning with 10 learners from the 1000-world offline policies, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --init data/flock/offline_k10_x10/seed_{seed}/model.pt --data data/flock/data_k10_x10
      --out data/flock/online_k10_x10 --seeds 5 --set env.learners=10 --no-progress --no-record
    deps:
      - data/flock/data_k10_x10
      - data/flock/offline_k10_x10
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/flock/online_k10_x10

  flock_cbc_k10_x10:
    desc: continuous BC on the 10-learner dataset of 1000 worlds, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/flock/cdata_k10_x10 --out data/flock/cbc_k10_x10 --seeds 5 --set env.learners=10
      --no-progress --no-record
    deps:
      - data/flock/cdata_k10_x10
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/flock/cbc_k10_x10

  flock_data_k1_x10:
    desc: the discrete dataset of one learner in 10,000 worlds (the learner-steps of 1000 worlds of 10 learners)
    wdir: ..
    cmd: >-
      flock generate --set generate.episodes=10000 --out data/flock/data_k1_x10 --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/data_k1_x10

  flock_cdata_k1_x10:
    desc: the continuous dataset of one learner in 10,000 worlds
    wdir: ..
    cmd: >-
      flock generate --actions continuous --set generate.episodes=10000 --out data/flock/cdata_k1_x10 --no-progress --no-record
    deps:
      - flock
    params:
      - env
      - generate
    outs:
      - data/flock/cdata_k1_x10

  flock_bc_k1_x10:
    desc: behaviour cloning on one learner in 10,000 worlds, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --data data/flock/data_k1_x10 --out data/flock/bc_k1_x10 --seeds 5 --no-progress --no-record
    deps:
      - data/flock/data_k1_x10
      - flock
    params:
      - env
      - cloning
      - ddqn
      - bc
      - evaluate
    outs:
      - data/flock/bc_k1_x10

  flock_offline_k1_x10:
    desc: offline Double DQN on one learner in 10,000 worlds, 5 seeds, seed s from BC seed s
    wdir: ..
    cmd: >-
      flock train --stage offline --data data/flock/data_k1_x10 --init data/flock/bc_k1_x10/seed_{seed}/model.pt
      --out data/flock/offline_k1_x10 --seeds 5 --no-progress --no-record
    deps:
      - data/flock/data_k1_x10
      - data/flock/bc_k1_x10
      - flock
    params:
      - env
      - ddqn
      - offline
      - evaluate
    outs:
      - data/flock/offline_k1_x10

  flock_online_k1_x10:
    desc: online Double DQN fine-tuning of one learner from the 10,000-world offline policies, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage online --init data/flock/offline_k1_x10/seed_{seed}/model.pt --data data/flock/data_k1_x10
      --out data/flock/online_k1_x10 --seeds 5 --no-progress --no-record
    deps:
      - data/flock/data_k1_x10
      - data/flock/offline_k1_x10
      - flock
    params:
      - env
      - ddqn
      - evaluate
      - online
    outs:
      - data/flock/online_k1_x10

  flock_cbc_k1_x10:
    desc: continuous BC on one learner in 10,000 worlds, 5 seeds
    wdir: ..
    cmd: >-
      flock train --stage bc --algo cbc --data data/flock/cdata_k1_x10 --out data/flock/cbc_k1_x10 --seeds 5 --no-progress --no-record
    deps:
      - data/flock/cdata_k1_x10
      - flock
    params:
      - env
      - cloning
      - td3
      - bc
      - evaluate
    outs:
      - data/flock/cbc_k1_x10

  flock_deploy:
    desc: every seed of every flock-study policy acting as 10 learners on the 1000 evaluation worlds, and the references
    wdir: ..
    cmd:
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/bc/seed_0/model.pt --each seed_1=data/seeds/bc/seed_1/model.pt --each seed_2=data/seeds/bc/seed_2/model.pt --each seed_3=data/seeds/bc/seed_3/model.pt --each seed_4=data/seeds/bc/seed_4/model.pt --out data/flock/deployed/bc_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/bc_k3/seed_0/model.pt --each seed_1=data/flock/bc_k3/seed_1/model.pt --each seed_2=data/flock/bc_k3/seed_2/model.pt --each seed_3=data/flock/bc_k3/seed_3/model.pt --each seed_4=data/flock/bc_k3/seed_4/model.pt --out data/flock/deployed/bc_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/bc_k10/seed_0/model.pt --each seed_1=data/flock/bc_k10/seed_1/model.pt --each seed_2=data/flock/bc_k10/seed_2/model.pt --each seed_3=data/flock/bc_k10/seed_3/model.pt --each seed_4=data/flock/bc_k10/seed_4/model.pt --out data/flock/deployed/bc_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/offline/seed_0/model.pt --each seed_1=data/seeds/offline/seed_1/model.pt --each seed_2=data/seeds/offline/seed_2/model.pt --each seed_3=data/seeds/offline/seed_3/model.pt --each seed_4=data/seeds/offline/seed_4/model.pt --out data/flock/deployed/offline_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/offline_k3/seed_0/model.pt --each seed_1=data/flock/offline_k3/seed_1/model.pt --each seed_2=data/flock/offline_k3/seed_2/model.pt --each seed_3=data/flock/offline_k3/seed_3/model.pt --each seed_4=data/flock/offline_k3/seed_4/model.pt --out data/flock/deployed/offline_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/offline_k10/seed_0/model.pt --each seed_1=data/flock/offline_k10/seed_1/model.pt --each seed_2=data/flock/offline_k10/seed_2/model.pt --each seed_3=data/flock/offline_k10/seed_3/model.pt --each seed_4=data/flock/offline_k10/seed_4/model.pt --out data/flock/deployed/offline_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/online/seed_0/model.pt --each seed_1=data/seeds/online/seed_1/model.pt --each seed_2=data/seeds/online/seed_2/model.pt --each seed_3=data/seeds/online/seed_3/model.pt --each seed_4=data/seeds/online/seed_4/model.pt --out data/flock/deployed/online_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/online_k3/seed_0/model.pt --each seed_1=data/flock/online_k3/seed_1/model.pt --each seed_2=data/flock/online_k3/seed_2/model.pt --each seed_3=data/flock/online_k3/seed_3/model.pt --each seed_4=data/flock/online_k3/seed_4/model.pt --out data/flock/deployed/online_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/online_k10/seed_0/model.pt --each seed_1=data/flock/online_k10/seed_1/model.pt --each seed_2=data/flock/online_k10/seed_2/model.pt --each seed_3=data/flock/online_k10/seed_3/model.pt --each seed_4=data/flock/online_k10/seed_4/model.pt --out data/flock/deployed/online_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/onlinews_k10/seed_0/model.pt --each seed_1=data/flock/onlinews_k10/seed_1/model.pt --each seed_2=data/flock/onlinews_k10/seed_2/model.pt --each seed_3=data/flock/onlinews_k10/seed_3/model.pt --each seed_4=data/flock/onlinews_k10/seed_4/model.pt --out data/flock/deployed/onlinews_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/cbc/seed_0/model.pt --each seed_1=data/seeds/cbc/seed_1/model.pt --each seed_2=data/seeds/cbc/seed_2/model.pt --each seed_3=data/seeds/cbc/seed_3/model.pt --each seed_4=data/seeds/cbc/seed_4/model.pt --out data/flock/deployed/cbc_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/cbc_k3/seed_0/model.pt --each seed_1=data/flock/cbc_k3/seed_1/model.pt --each seed_2=data/flock/cbc_k3/seed_2/model.pt --each seed_3=data/flock/cbc_k3/seed_3/model.pt --each seed_4=data/flock/cbc_k3/seed_4/model.pt --out data/flock/deployed/cbc_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/cbc_k10/seed_0/model.pt --each seed_1=data/flock/cbc_k10/seed_1/model.pt --each seed_2=data/flock/cbc_k10/seed_2/model.pt --each seed_3=data/flock/cbc_k10/seed_3/model.pt --each seed_4=data/flock/cbc_k10/seed_4/model.pt --out data/flock/deployed/cbc_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/td3bc/seed_0/model.pt --each seed_1=data/seeds/td3bc/seed_1/model.pt --each seed_2=data/seeds/td3bc/seed_2/model.pt --each seed_3=data/seeds/td3bc/seed_3/model.pt --each seed_4=data/seeds/td3bc/seed_4/model.pt --out data/flock/deployed/td3bc_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/td3bc_k3/seed_0/model.pt --each seed_1=data/flock/td3bc_k3/seed_1/model.pt --each seed_2=data/flock/td3bc_k3/seed_2/model.pt --out data/flock/deployed/td3bc_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/td3bc_k10/seed_0/model.pt --each seed_1=data/flock/td3bc_k10/seed_1/model.pt --each seed_2=data/flock/td3bc_k10/seed_2/model.pt --out data/flock/deployed/td3bc_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/seeds/td3_wsrl_bc5/seed_0/model.pt --each seed_1=data/seeds/td3_wsrl_bc5/seed_1/model.pt --each seed_2=data/seeds/td3_wsrl_bc5/seed_2/model.pt --each seed_3=data/seeds/td3_wsrl_bc5/seed_3/model.pt --each seed_4=data/seeds/td3_wsrl_bc5/seed_4/model.pt --out data/flock/deployed/td3_k1 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/td3_k3/seed_0/model.pt --each seed_1=data/flock/td3_k3/seed_1/model.pt --each seed_2=data/flock/td3_k3/seed_2/model.pt --out data/flock/deployed/td3_k3 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/td3_k10/seed_0/model.pt --each seed_1=data/flock/td3_k10/seed_1/model.pt --each seed_2=data/flock/td3_k10/seed_2/model.pt --out data/flock/deployed/td3_k10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/bc_k10_x10/seed_0/model.pt --each seed_1=data/flock/bc_k10_x10/seed_1/model.pt --each seed_2=data/flock/bc_k10_x10/seed_2/model.pt --each seed_3=data/flock/bc_k10_x10/seed_3/model.pt --each seed_4=data/flock/bc_k10_x10/seed_4/model.pt --out data/flock/deployed/bc_k10_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/offline_k10_x10/seed_0/model.pt --each seed_1=data/flock/offline_k10_x10/seed_1/model.pt --each seed_2=data/flock/offline_k10_x10/seed_2/model.pt --each seed_3=data/flock/offline_k10_x10/seed_3/model.pt --each seed_4=data/flock/offline_k10_x10/seed_4/model.pt --out data/flock/deployed/offline_k10_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/online_k10_x10/seed_0/model.pt --each seed_1=data/flock/online_k10_x10/seed_1/model.pt --each seed_2=data/flock/online_k10_x10/seed_2/model.pt --each seed_3=data/flock/online_k10_x10/seed_3/model.pt --each seed_4=data/flock/online_k10_x10/seed_4/model.pt --out data/flock/deployed/online_k10_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/cbc_k10_x10/seed_0/model.pt --each seed_1=data/flock/cbc_k10_x10/seed_1/model.pt --each seed_2=data/flock/cbc_k10_x10/seed_2/model.pt --each seed_3=data/flock/cbc_k10_x10/seed_3/model.pt --each seed_4=data/flock/cbc_k10_x10/seed_4/model.pt --out data/flock/deployed/cbc_k10_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/bc_k1_x10/seed_0/model.pt --each seed_1=data/flock/bc_k1_x10/seed_1/model.pt --each seed_2=data/flock/bc_k1_x10/seed_2/model.pt --each seed_3=data/flock/bc_k1_x10/seed_3/model.pt --each seed_4=data/flock/bc_k1_x10/seed_4/model.pt --out data/flock/deployed/bc_k1_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/offline_k1_x10/seed_0/model.pt --each seed_1=data/flock/offline_k1_x10/seed_1/model.pt --each seed_2=data/flock/offline_k1_x10/seed_2/model.pt --each seed_3=data/flock/offline_k1_x10/seed_3/model.pt --each seed_4=data/flock/offline_k1_x10/seed_4/model.pt --out data/flock/deployed/offline_k1_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/online_k1_x10/seed_0/model.pt --each seed_1=data/flock/online_k1_x10/seed_1/model.pt --each seed_2=data/flock/online_k1_x10/seed_2/model.pt --each seed_3=data/flock/online_k1_x10/seed_3/model.pt --each seed_4=data/flock/online_k1_x10/seed_4/model.pt --out data/flock/deployed/online_k1_x10 --no-record
      - flock evaluate --set env.learners=10 --each seed_0=data/flock/cbc_k1_x10/seed_0/model.pt --each seed_1=data/flock/cbc_k1_x10/seed_1/model.pt --each seed_2=data/flock/cbc_k1_x10/seed_2/model.pt --each seed_3=data/flock/cbc_k1_x10/seed_3/model.pt --each seed_4=data/flock/cbc_k1_x10/seed_4/model.pt --out data/flock/deployed/cbc_k1_x10 --no-record
      - flock evaluate --policy boids --json data/flock/deployed/reference/boids.json
      - flock evaluate --learners 10 --json data/flock/deployed/reference/expert.json
      - flock evaluate --learners 10 --actions continuous --json data/flock/deployed/reference/expert_continuous.json
    deps:
      - data/seeds/bc
      - data/flock/bc_k3
      - data/flock/bc_k10
      - data/seeds/offline
      - data/flock/offline_k3
      - data/flock/offline_k10
      - data/seeds/online
      - data/flock/online_k3
      - data/flock/online_k10
      - data/flock/onlinews_k10
      - data/seeds/cbc
      - data/flock/cbc_k3
      - data/flock/cbc_k10
      - data/seeds/td3bc
      - data/flock/td3bc_k3
      - data/flock/td3bc_k10
      - data/seeds/td3
      - data/flock/td3_k3
      - data/flock/td3_k10
      - data/flock/bc_k10_x10
      - data/flock/offline_k10_x10
      - data/flock/online_k10_x10
      - data/flock/cbc_k10_x10
      - data/flock/bc_k1_x10
      - data/flock/offline_k1_x10
      - data/flock/online_k1_x10
      - data/flock/cbc_k1_x10
      - flock
    params:
      - env
      - evaluate
    outs:
      - data/flock/deployed

  flock_report:
    desc: the flock study report, deployed scores and flock metrics over seeds, P(k learners > one), against the boids
    wdir: ..
    cmd: >-
      flock report --flock --data data/flock/deployed --out data/flock/report
    deps:
      - data/flock/deployed
      - flock
    params:
      - evaluate
    outs:
      - data/flock/report
