#!/usr/bin/env bash
# The commands that produced the shipped uniform-point checkpoints (README.md here has the
# figures; the push and transport "ours" and "object" models on box corners come from
# train_table1.sh instead).
# Usage: bash models/checkpoints/train_defaults.sh QUEUE
#   QUEUE: transport | push_sweep | all (the full models of Table 1: {skill}_ours_full, _robocraft,
#   _object), reduced ("ours" reduced for the planner's 2 s target, {skill}_ours.pt: 8 particles
#   per object; sweep 4 senders per relation, width 48; push 6 and 64; transport 4 and 32),
#   reduced_p16_transport_push | reduced_p16_sweep ({skill}_ours_p16.pt, the second opinion:
#   16 particles, 6 senders, width 64). Two queues ran side by side, one thread each
#   (OMP_NUM_THREADS=1).
#   NB: the push and transport lines of `all` (_object) and `reduced` (_ours) write the
#   uniform-point models over the shipped corner models of the same names; of those two
#   queues only sweep_object.pt and sweep_ours.pt are shipped as trained here.
# Datasets first (not committed):
#   executive collect --skill S --episodes 300 --workers 2 --seed 0 --out data/S/train
#   executive collect --skill S --episodes 60 --workers 2 --seed 1 --out data/S/test
set -euo pipefail
cd "$(dirname "$0")/../.."
EXECUTIVE=${EXECUTIVE:-.venv/bin/executive}
# These checkpoints predate the geometric particles and the step budget: each trains on a
# prefix of the uniform samples (--particle-layout uniform) until its wall-time budget or 15
# epochs without a better validation loss, as they were made.
RECIPE=(--particle-layout uniform --steps 1000000000 --patience 15)
train() {  # skill model budget_s (the full "ours" is shipped as {skill}_ours_full.pt)
    local name=$2; [[ $2 == ours ]] && name=ours_full
    "$EXECUTIVE" train --skill "$1" --model "$2" --data "data/$1/train" --out "models/checkpoints/$1_$name.pt" \
        --particles-per-object 32 --hidden 64 --time-budget-s "$3" --seed 0 "${RECIPE[@]}"
}
train_reduced() {  # skill budget_s particles senders width name
    "$EXECUTIVE" train --skill "$1" --model ours --data "data/$1/train" --out "models/checkpoints/$1_$6.pt" \
        --particles-per-object "$3" --max-neighbours "$4" --hidden "$5" --time-budget-s "$2" --seed 0 "${RECIPE[@]}"
}
queue=${1:-all}
if [[ $queue == transport || $queue == all ]]; then
    for model in ours robocraft object; do train transport "$model" 900; done
fi
if [[ $queue == push_sweep || $queue == all ]]; then
    for skill in push sweep; do for model in ours robocraft object; do train "$skill" "$model" 600; done; done
fi
if [[ $queue == reduced ]]; then  # ran as two queues: transport | push, then sweep
    train_reduced transport 900 8 4 32 ours
    train_reduced push 600 8 6 64 ours
    train_reduced sweep 600 8 4 48 ours
fi
if [[ $queue == reduced_p16_transport_push ]]; then
    train_reduced transport 900 16 6 64 ours_p16
    train_reduced push 600 16 6 64 ours_p16
fi
if [[ $queue == reduced_p16_sweep ]]; then
    train_reduced sweep 600 16 6 64 ours_p16
fi
