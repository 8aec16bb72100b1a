"""The planner's float type follows the CPU: bfloat16 only where oneDNN runs it natively.

On an AVX2-only CPU oneDNN refuses to build bfloat16 linear kernels, so a planner that held
its weights in bfloat16 there failed every plan ("could not create a primitive descriptor");
these tests hold the choice and that the chosen path plans on the CPU they run on.
"""

from __future__ import annotations

import pytest
import torch

from models.dynamics.message_passing import fused_path_available
from models.dynamics.precision import PLANNING_DTYPE_VARIABLE, native_bfloat16, planning_dtype
from models.dynamics.training import TrainingError, load_planning_model
from models.planning.batched_rollout import rollout_candidates
from tests.unit.test_batched_rollout import GRIPPER, _key_poses, _model, _scene


def test_the_planning_dtype_is_bfloat16_exactly_where_the_cpu_runs_it_natively(monkeypatch):
    monkeypatch.delenv(PLANNING_DTYPE_VARIABLE, raising=False)
    assert planning_dtype() == (torch.bfloat16 if native_bfloat16() else torch.float32)
    assert fused_path_available(torch.bfloat16) == (fused_path_available() and native_bfloat16())


def test_the_planning_dtype_can_be_forced_to_float32_and_bad_names_are_refused(monkeypatch):
    monkeypatch.setenv(PLANNING_DTYPE_VARIABLE, "float32")
    assert planning_dtype() == torch.float32
    monkeypatch.setenv(PLANNING_DTYPE_VARIABLE, "float16")
    with pytest.raises(
        ValueError, match=f"{PLANNING_DTYPE_VARIABLE} must be bfloat16 or float32, not 'float16'"
    ):
        planning_dtype()
    from executive.cell.planning import default_checkpoint

    with pytest.raises(TrainingError, match="must be bfloat16 or float32") as refused:
        load_planning_model(default_checkpoint("push", "ours"))  # one line, as any loading error
    assert "\n" not in str(refused.value)
    if not native_bfloat16():
        monkeypatch.setenv(PLANNING_DTYPE_VARIABLE, "bfloat16")
        with pytest.raises(ValueError, match="no native bfloat16"):
            planning_dtype()


@pytest.mark.parametrize("forced", ["", "float32"])
def test_a_planning_model_rolls_out_on_this_cpu_in_the_type_it_is_held_in(monkeypatch, forced):
    """A shipped checkpoint loaded for planning plans here (no oneDNN refusal), and a float32
    one rolls in float32: the same values as the explicit float32 rollout, bit for bit."""
    from executive.cell.planning import default_checkpoint

    monkeypatch.setenv(PLANNING_DTYPE_VARIABLE, forced)
    shipped = load_planning_model(default_checkpoint("push", "ours"))
    assert next(shipped.parameters()).dtype == planning_dtype()

    generator = torch.Generator().manual_seed(3)
    scene = _scene(generator)
    model = _model().to(planning_dtype())
    layouts = torch.rand(6, GRIPPER, 3, generator=generator) * 0.02
    positions, quaternions = _key_poses(generator, 5, 0, 5)
    with torch.no_grad():
        predicted = rollout_candidates(model, scene, positions, quaternions, layouts)
        assert torch.isfinite(predicted).all()
        assert (predicted - scene.object_particles).abs().amax() > 1e-4  # the gripper moved something
        if planning_dtype() == torch.float32:
            explicit = rollout_candidates(model, scene, positions, quaternions, layouts, bfloat16=False)
            assert torch.equal(predicted, explicit)
