"""Benchmark of the simulated cell: control rate, resets, rendering. Prints its figures.

Usage: .venv/bin/python benchmarks/bench_cell.py [--cell cell_configs/shelf_035.yaml]

Everything is measured in one run on the same model, so the ratios compare like with like
on a shared, noisy machine:
  * control steps/s of the cell at its control rate (robosuite env.step with the OSC
    controller holding the arm still) against raw mujoco.mj_step on the same model, expressed in
    control steps' worth of physics;
  * reset times: full model rebuild, in-place resize to a new seed (random boxes), a
    pose-only reset (catalog cell), and restoring a saved flat state; settling is included
    where the reset does it and reported separately;
  * render frames/s per camera at the configured resolution.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco

from executive.cell.open import open_cell
from executive.config.loading import load_cell


def _median_s(function, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        samples.append(time.perf_counter() - started)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="cell_configs/shelf_035.yaml")
    parser.add_argument("--catalog-cell", default="cell_configs/setup_a.yaml")
    parser.add_argument("--steps", type=int, default=400, help="control steps to time")
    args = parser.parse_args()

    cell = load_cell(args.cell)
    print(f"building {args.cell} ...", flush=True)
    started = time.perf_counter()
    session = open_cell(cell, 0, render=True)
    first_build_s = time.perf_counter() - started
    sim = session.simulator  # the physics itself: this benchmark times the simulator
    env = sim.env
    substeps = int(round(env.control_timestep / env.model_timestep))
    for _ in range(20):  # warm up (numba JIT of robosuite's controller)
        sim.hold(1)

    print(f"timing {args.steps} control steps ...", flush=True)
    started = time.perf_counter()
    sim.hold(args.steps)
    control_steps_per_s = args.steps / (time.perf_counter() - started)

    data = sim.data.__copy__()  # same model, same state, stepped without the controller
    raw_steps = args.steps * substeps
    started = time.perf_counter()
    for _ in range(raw_steps):
        mujoco.mj_step(sim.model, data)
    raw_steps_per_s = raw_steps / (time.perf_counter() - started)
    raw_control_equivalent = raw_steps_per_s / substeps

    print("timing resets ...", flush=True)
    seeds = iter(range(100, 10_000))
    resize_s = _median_s(lambda: sim.reset(next(seeds)), 15)
    settle_steps = sim.last_reset.settle_steps

    rebuild_s = _median_s(lambda: sim.reset(next(seeds), force_rebuild=True), 5)
    saved = env.sim.get_state().flatten()

    def restore():
        env.sim.set_state_from_flattened(saved)
        env.sim.forward()

    restore_s = _median_s(restore, 200)

    def settle_only():
        env.sim.set_state_from_flattened(saved)
        sim._settle()

    settle_s = _median_s(settle_only, 5)

    catalog_session = open_cell(load_cell(args.catalog_cell), 0)
    catalog_sim = catalog_session.simulator
    catalog_seeds = iter(range(100, 10_000))
    pose_only_s = _median_s(lambda: catalog_sim.reset(next(catalog_seeds)), 15)
    catalog_session.close()

    print("timing rendering ...", flush=True)
    render_rows = []
    for camera in cell.config.cameras:
        sim.render(camera.name)
        fps = 1.0 / _median_s(lambda name=camera.name: sim.render(name), 30)
        width, height = camera.resolution_px
        render_rows.append((camera.name, f"{width}x{height}", fps))
    session.close()

    print()
    print(
        f"## Simulated cell benchmark ({cell.config.cell_id}, {1 / env.control_timestep:g} Hz control, "
        f"{substeps} physics steps of {env.model_timestep * 1000:g} ms each)"
    )
    print()
    print("| quantity | value |")
    print("|---|---|")
    print(
        f"| control steps/s (env.step, OSC) | {control_steps_per_s:.0f} ({control_steps_per_s * env.control_timestep:.1f}x real time) |"
    )
    print(
        f"| raw mj_step/s on the same model | {raw_steps_per_s:.0f} (= {raw_control_equivalent:.0f} control steps/s) |"
    )
    print(f"| control step cost / raw physics cost | {raw_control_equivalent / control_steps_per_s:.1f}x |")
    print(f"| first build (incl. settle) | {first_build_s * 1000:.0f} ms |")
    print(f"| new seed, full model rebuild + settle | {rebuild_s * 1000:.1f} ms |")
    print(
        f"| new seed, in-place resize + settle | {resize_s * 1000:.1f} ms (last settle {settle_steps} steps) |"
    )
    print(
        f"| new seed, pose-only ({load_cell(args.catalog_cell).config.cell_id}) + settle | {pose_only_s * 1000:.1f} ms |"
    )
    print(f"| settle alone | {settle_s * 1000:.1f} ms |")
    print(f"| restore saved flat state + forward | {restore_s * 1000:.3f} ms |")
    for name, resolution, fps in render_rows:
        print(f"| render {name} {resolution} (RGB, Mesa llvmpipe) | {fps:.0f} frames/s |")


if __name__ == "__main__":
    main()
