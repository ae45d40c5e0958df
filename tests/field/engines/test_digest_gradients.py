"""Both engines' gradients agree on the answer digest's own inputs (free and colliding Panda
configurations against every shipped scene): the digest hashes each engine alone, so a torch-only
gradient error would change its hash without any other test noticing."""

import numpy as np
import torch

from cssdf.experiments import answer_digest
from cssdf.field.pretrained import load_field


def test_engines_agree_on_the_digests_configurations():
    compiled, reference = load_field("panda"), load_field("panda")
    compiled.engine, reference.engine = "compiled", "torch"
    gen = torch.Generator().manual_seed(17)  # answer_digest.digest's draw
    configs, clouds = answer_digest._configurations(compiled, gen), answer_digest._clouds(compiled, gen)
    worst = {}
    for kind in ("free", "self_colliding"):
        for name, cloud in clouds.items():
            a, b = compiled.query(configs[kind], cloud), reference.query(configs[kind], cloud)
            assert np.array_equal(a.index.numpy(), b.index.numpy()), (kind, name)
            np.testing.assert_allclose(a.distance.numpy(), b.distance.numpy(), atol=1e-4)
            worst[(kind, name)] = float(np.abs(a.gradient.numpy() - b.gradient.numpy()).max())
    assert max(worst.values()) < 1e-3, {k: v for k, v in worst.items() if v >= 1e-3}
