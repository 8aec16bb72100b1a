"""The RL protocol's pure parts: rate names, the sweep budget, learning curves from episode logs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from executive.rl.curves import plot_curves, read_curve, rolling_mean  # noqa: E402
from executive.rl.methods import METHODS  # noqa: E402
from executive.rl.protocol import quarter_budget, rate_name, sweep_folder  # noqa: E402

HEADER = (
    '#{"t_start": 0.0, "env_id": "None"}\nr,l,t,final_mse_mm2,final_emd_mm,final_cd_mm,success,item_stowed\n'
)


def test_rate_names_and_folders_spell_the_sweep_as_the_docs_do(tmp_path):
    assert [rate_name(rate) for rate in (1e-4, 3e-4, 1e-3)] == ["1e-4", "3e-4", "1e-3"]
    assert sweep_folder(tmp_path, "shelf_035", "sac", 3e-4) == tmp_path / "shelf_035" / "sac" / "lr_3e-4"


def test_the_sweep_budget_is_a_quarter_of_each_methods_rounded_up():
    assert {name: quarter_budget(m) for name, m in METHODS.items()} == {
        name: -(-m.default_steps // 4) for name, m in METHODS.items()
    }
    assert all(4 * quarter_budget(m) >= m.default_steps for m in METHODS.values())


def test_a_curve_joins_the_segments_in_step_order_and_counts_steps_from_each_segments_start(tmp_path):
    logs = tmp_path / "run" / "logs"
    logs.mkdir(parents=True)
    (logs / "from_step_000000006.monitor.csv").write_text(HEADER + "-3.0,3,9.0,3000.0,1,1,True,True\n")
    (logs / "from_step_000000000.monitor.csv").write_text(
        HEADER + "-9.0,3,1.0,9000.0,1,1,False,False\n-6.0,2,2.0,6000.0,1,1,False,True\n"
    )
    curve = read_curve(tmp_path / "run", "lr 3e-4")
    assert curve.label == "lr 3e-4" and len(curve) == 3
    assert curve.env_steps.tolist() == [3, 5, 9]
    assert curve.episode_return.tolist() == [-9.0, -6.0, -3.0]
    assert curve.final_mse_mm2.tolist() == [9000.0, 6000.0, 3000.0]
    assert curve.success.tolist() == [False, False, True]
    plot_curves([curve], tmp_path / "curve.png", "param_ppo on shelf_035", "primitive executions")
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_run_without_episode_logs_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no \\*.monitor.csv"):
        read_curve(tmp_path / "run")


def test_the_running_mean_covers_the_window_before_each_episode():
    assert rolling_mean(np.array([1.0, 3.0, 5.0, 7.0]), window=2).tolist() == [1.0, 2.0, 4.0, 6.0]
    assert rolling_mean(np.array([2.0]), window=10).tolist() == [2.0]
