#!/usr/bin/env bash
# Table 1 on geometric particles (box corners, the fixtures' 5 cm grid): the trainings behind
# benchmarks/table1.py, each a fixed budget of optimiser steps, one thread each.
# Usage: bash models/checkpoints/train_table1.sh SKILL [JOB ...]
#   JOB = row:model:seed[:flags]; without JOBs, the skill's default list below.
#   Checkpoints go to out/table1/ckpt/SKILL_ROW_sSEED.pt. A job whose checkpoint exists is
#   skipped; one with a resume file (an interrupted run) continues from it (--resume), so the
#   script can be stopped and started again at any time.
# Datasets first (not committed; format 2: masses, catalog keys, fixture boxes):
#   executive collect --skill S --episodes 300 --workers 2 --seed 0 --out data/S/train
#   executive collect --skill S --episodes 60 --workers 2 --seed 1 --out data/S/test
set -euo pipefail
cd "$(dirname "$0")/../.."
EXECUTIVE=${EXECUTIVE:-.venv/bin/executive}
STEPS=${STEPS:-3000}
skill=$1; shift
case $skill in
    push) shape=(--hidden 64 --max-neighbours 6) ;;   # the shipped push model's width and senders
    transport) shape=(--hidden 32 --max-neighbours 4) ;;
    sweep) shape=(--hidden 48 --max-neighbours 4) ;;
    *) echo "unknown skill $skill" >&2; exit 2 ;;
esac
jobs=("$@")
if [[ ${#jobs[@]} -eq 0 ]]; then
    jobs=(ours:ours:0 object:object:0 ours:ours:1 object:object:1 ours:ours:2 object:object:2
          oursmass:ours:0:--mass-feature objectmass:object:0:--mass-feature
          oursshuffled:ours:0:--mass-feature,--shuffle-mass)
    if [[ $skill == push ]]; then  # the width sweep (seed 0), then seeds 1-2 at the chosen width
        jobs+=(oursh32:ours:0:--hidden,32 objecth32:object:0:--hidden,32
               oursh128:ours:0:--hidden,128 objecth128:object:0:--hidden,128
               oursh128:ours:1:--hidden,128 objecth128:object:1:--hidden,128
               oursh128:ours:2:--hidden,128 objecth128:object:2:--hidden,128)
    fi
fi
mkdir -p out/table1/ckpt
for job in "${jobs[@]}"; do
    IFS=: read -r row model seed flags <<< "$job"
    out=out/table1/ckpt/${skill}_${row}_s${seed}.pt
    [[ -f $out ]] && continue
    resume=(); [[ -f ${out%.pt}.resume.pt ]] && resume=(--resume)
    IFS=, read -r -a extra <<< "${flags:-}"
    OMP_NUM_THREADS=1 "$EXECUTIVE" train --skill "$skill" --model "$model" --data "data/$skill/train" --out "$out" \
        --steps "$STEPS" --seed "$seed" --particle-layout corners "${shape[@]}" "${extra[@]}" "${resume[@]}"
done
