"""Pins: the shipped fields' accuracy on small fresh held-out sets, and the auto engine's choice.

The sets are new points (other seeds than any shipped folder), exact labels, one configuration per
point: planar2 over its box, Panda within its joint limits (where the shipped runs trained). Measured
at 416e719: planar2 MAE 0.0080 / similarity 0.967, Panda 0.0119 / 0.956, boundary FPR and FNR 0 for
both (2 cores, 4 s each). The bounds below leave room for round-off, not for a regression."""

import pytest

import cssdf
from cssdf.data.generate import GenerateConfig, generate
from cssdf.build.evaluate import field_metrics, held_out_samples
from cssdf.field.distance_field import AUTO_TORCH_BATCH, AUTO_TORCH_BATCH_POINTS, AUTO_TORCH_PAIRS
from cssdf.field.rules.first_order import Blend


@pytest.mark.parametrize(
    "name, box, seed, mae, similarity",
    [("planar2", "extended", 101, 0.010, 0.96), ("panda", "limits", 102, 0.014, 0.95)],
)
def test_shipped_field_accuracy_on_fresh_points(tmp_path, name, box, seed, mae, similarity):
    robot = cssdf.load_robot(name)
    generate(
        robot, tmp_path, GenerateConfig(samples=3000, seed=seed, box=box, group_size=1, shard_size=3000), progress=False
    )
    x, d, g = held_out_samples(robot, tmp_path)
    assert len(x) >= 2800
    m = field_metrics(cssdf.load_field(name), x, d, g)
    assert m.mae <= mae, m.mae
    assert m.grad_similarity >= similarity, m.grad_similarity
    assert m.fnr == 0.0 and m.fpr <= 0.005, (m.fnr, m.fpr)  # the certified signs: no missed collision


def test_auto_engine_choice_is_pinned():
    field = cssdf.load_field("panda")
    field.blend = Blend()  # the rule without the blend (with it, the compiled kernel always answers)
    assert field._compiled_for(1, 1000, cull=True)
    assert field._compiled_for(AUTO_TORCH_BATCH - 1, 1000, cull=True)
    assert not field._compiled_for(AUTO_TORCH_BATCH, 1000, cull=True)
    assert field._compiled_for(AUTO_TORCH_BATCH, AUTO_TORCH_BATCH_POINTS + 1, cull=True)
    assert not field._compiled_for(2, AUTO_TORCH_PAIRS, cull=False)
    assert field._compiled_for(1, AUTO_TORCH_PAIRS, cull=False)
    field.blend = Blend(0.4, 0.8, 0.1, 0.2)
    assert field._compiled_for(AUTO_TORCH_BATCH, 1000, cull=True)
    field.engine = "torch"
    assert not field._compiled_for(1, 10, cull=True)
    field.engine = "compiled"
    assert field._compiled_for(10_000, 10_000, cull=False)
