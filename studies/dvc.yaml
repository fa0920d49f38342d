# flock's seed study (SPEC section 10): every stage of the main pipeline over several training seeds,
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
      - dqn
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
      - dqn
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
      - dqn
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
      - dqn
      - evaluate
      - online
    outs:
      - data/seeds/online_scratch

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
      - dqn
      - evaluate
      - online.steps
      - online.num_envs
      - online.learning_starts
      - online.checkpoint_every
      - online.seed
    outs:
      - data/studies/online_scratch_dqn

  seeds_report:
    desc: mean, IQM and 95% CI per stage, probabilities of improvement, learning curves with bands
    wdir: ..
    cmd: flock aggregate data/seeds --out data/seeds/report
    deps:
      - data/seeds/bc
      - data/seeds/offline
      - data/seeds/online
      - data/seeds/online_scratch
      - flock
    outs:
      - data/seeds/report
