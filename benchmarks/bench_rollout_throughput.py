"""Candidates per second: a batch of candidate actions rolled through one skill's key poses.

Usage: .venv/bin/python benchmarks/bench_rollout_throughput.py --checkpoint models/checkpoints/push_ours.pt
       --data data/push/test [--candidates 1000] [--chunk 100] [--threads 2]

Takes one test episode's start scene and its recorded gripper motions, perturbs the planned
gripper motion per candidate (as different skill parameters would), and rolls all candidates
through every key pose with the model, in chunks. Prints candidates/s and seconds per 1,000
candidates: the plain rollout's throughput, before the planner's pool, shared prefix and
fused path (docs/planner.md, "Speed").
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from models.dynamics.dataset import load_dataset
from models.dynamics.training import MAX_FIXTURES, MAX_OBJECTS, load_model
from models.dynamics.transitions import collate, episode_transitions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--candidates", type=int, default=1000)
    parser.add_argument("--chunk", type=int, default=100)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = load_model(args.checkpoint)
    _, episodes, _ = load_dataset(args.data)
    episode = max(episodes, key=lambda e: e.frames)
    transitions = episode_transitions(
        episode,
        getattr(model.config, "particles_per_object", None),
        getattr(model.config, "gripper_particles", None),
        getattr(model.config, "particle_layout", "uniform"),
    )
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    with torch.no_grad():
        for first in range(0, args.candidates, args.chunk):
            count = min(args.chunk, args.candidates - first)
            current = np.repeat(transitions[0]["object_particles"][None], count, axis=0)
            for transition in transitions:
                steps = []
                for candidate in range(count):
                    step = dict(transition)
                    step["object_particles"] = current[candidate]
                    step["object_offsets"] = current[candidate] - current[candidate].mean(
                        axis=1, keepdims=True
                    )
                    step["object_next"] = current[candidate]
                    step["gripper_motion"] = transition["gripper_motion"] + rng.normal(scale=0.01, size=3)
                    steps.append(step)
                objects, _ = model(collate(steps, MAX_OBJECTS, MAX_FIXTURES))
                current = objects[:, : current.shape[1]].numpy()
    elapsed = time.perf_counter() - started
    print(
        f"model {args.checkpoint}: {len(transitions)} key poses, {args.candidates} candidates in {elapsed:.1f} s"
    )
    print(
        f"candidates/s: {args.candidates / elapsed:.1f}; seconds per 1,000 candidates: {1000 * elapsed / args.candidates:.1f}"
    )


if __name__ == "__main__":
    main()
