#!/usr/bin/env bash
# The commands that produced the shipped checkpoints (see README.md here for the figures).
# Usage: bash models/checkpoints/train_defaults.sh QUEUE
#   QUEUE: transport | push_sweep | all (the full models of Table 1: {skill}_ours_full, _robocraft,
#   _object), reduced_transport_push | reduced_sweep (the shipped default "ours", {skill}_ours.pt:
#   16 particles per object, 6 senders per relation). Two queues ran side by side, one thread each.
# Datasets first (not committed):
#   executive collect --skill S --episodes 300 --workers 2 --seed 0 --out data/S/train
#   executive collect --skill S --episodes 60 --workers 2 --seed 1 --out data/S/test
set -euo pipefail
cd "$(dirname "$0")/../.."
EXECUTIVE=${EXECUTIVE:-.venv/bin/executive}
train() {  # skill model budget_s (the full "ours" is shipped as {skill}_ours_full.pt)
    local name=$2; [[ $2 == ours ]] && name=ours_full
    "$EXECUTIVE" train --skill "$1" --model "$2" --data "data/$1/train" --out "models/checkpoints/$1_$name.pt" \
        --particles-per-object 32 --hidden 64 --time-budget-s "$3" --seed 0
}
train_reduced() {  # skill budget_s
    "$EXECUTIVE" train --skill "$1" --model ours --data "data/$1/train" --out "models/checkpoints/$1_ours.pt" \
        --particles-per-object 16 --max-neighbours 6 --hidden 64 --time-budget-s "$2" --seed 0
}
queue=${1:-all}
if [[ $queue == transport || $queue == all ]]; then
    for model in ours robocraft object; do train transport "$model" 900; done
fi
if [[ $queue == push_sweep || $queue == all ]]; then
    for skill in push sweep; do for model in ours robocraft object; do train "$skill" "$model" 600; done; done
fi
if [[ $queue == reduced_transport_push ]]; then
    train_reduced transport 900
    train_reduced push 600
fi
if [[ $queue == reduced_sweep ]]; then
    train_reduced sweep 600
fi
