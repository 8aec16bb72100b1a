"""Seconds per training step of each dynamics model on a dataset (sizing the model).

Usage: .venv/bin/python benchmarks/bench_training_step.py --data data/push/train --skill push
       [--particles 64 32 16] [--hidden 96 64] [--threads 1]
Prints, per model and setting, the median seconds of one optimiser step (batch 8) and the
mean edge count per graph, all in one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from models.dynamics.particle_gnn import Normalisation
from models.dynamics.training import build_model, load_transitions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--skill", required=True)
    parser.add_argument("--particles", type=int, nargs="+", default=[64, 32])
    parser.add_argument("--hidden", type=int, nargs="+", default=[96])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=6)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"| model | particles/object | hidden | s per step (batch 8, {args.threads} thread) |")
    print("|---|---|---|---|")
    for particles in args.particles:
        batch = load_transitions(args.data, "train", particles)
        normalisation = Normalisation.from_batch(batch)
        rng = np.random.default_rng(0)
        for hidden in args.hidden:
            for kind in ("ours", "robocraft", "object"):
                model = build_model(
                    kind, args.skill, normalisation, hidden=hidden, particles_per_object=particles
                )
                optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
                times = []
                for _ in range(args.steps):
                    index = torch.from_numpy(rng.choice(len(batch), 8, replace=False))
                    started = time.perf_counter()
                    loss, _ = model.loss(batch.select(index))
                    optimiser.zero_grad()
                    loss.backward()
                    optimiser.step()
                    times.append(time.perf_counter() - started)
                print(f"| {kind} | {particles} | {hidden} | {statistics.median(times[1:]):.3f} |", flush=True)


if __name__ == "__main__":
    main()
