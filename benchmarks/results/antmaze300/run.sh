#!/bin/bash
# AntMaze umaze at 300k env steps, EGR-PO and SAC+HER seed $1 (default 0), one thread each, resumable:
# run again (any checkout) and each continues from its checkpoint under ~/exp/ant300.
cd ~/exp/ant300
s=${1:-0}
export MINARI_DATASETS_PATH=~/exp/minari OMP_NUM_THREADS=1 EGRPO_DEVICE=cpu
py=/work/main/.venv/bin/python
common="benchmark=antmaze_umaze preset=cpu progress=false seed=$s online.env_steps=300000 run_dir=$HOME/exp/ant300/pretrain_s$s"
$py -m egrpo_recipes.train $common algo=egrpo train_dir=$HOME/exp/ant300/egrpo_s$s hydra.run.dir=h/e$s >> egrpo_s$s.log 2>&1 &
$py -m egrpo_recipes.train $common algo=sac_her train_dir=$HOME/exp/ant300/sac_her_s$s hydra.run.dir=h/s$s >> sac_her_s$s.log 2>&1
wait
