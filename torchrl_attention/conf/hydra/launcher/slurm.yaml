# Slurm sweep: Hydra's submitit launcher (pip install -c constraints.txt -e ".[sweep]"); one fresh process per job.
#   python scripts/train.py -m hydra/launcher=slurm hydra.launcher.partition=cpu env=... seed='range(30)'
defaults:
  - submitit_slurm
  - _self_
timeout_min: 120
cpus_per_task: 1    # train.py runs one torch thread per job
mem_gb: 4
tasks_per_node: 1
nodes: 1
array_parallelism: 256
