# Local parallel sweep: Hydra's joblib launcher (pip install -c constraints.txt -e ".[sweep]").
#   python scripts/train.py -m hydra/launcher=local env=hopper,swimmer variant=ppo,att_ppo seed='range(5)'
# Jobs run in reused loky worker processes, one torch thread each (train.py pins it).
defaults:
  - joblib
  - _self_
n_jobs: -1          # one job per core; hydra.launcher.n_jobs=4 to leave cores free
