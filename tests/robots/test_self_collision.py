"""Self-collision from spheres: pair rules and hand-made cases."""

import numpy as np
import torch


def test_panda_pairs_exclude_same_adjacent_and_srdf(panda):
    pairs = panda.self_collision_pairs.numpy()
    links = [panda.link_names[i] for i in panda.sphere_link.tolist()]
    bodies = panda.sphere_body.numpy()
    parent = {i: j.parent for i, j in enumerate(panda.chain.joints)}
    parent[-1] = -2
    for a, b in pairs:
        assert bodies[a] != bodies[b]
        assert parent[bodies[a]] != bodies[b] and parent[bodies[b]] != bodies[a]
        assert frozenset((links[a], links[b])) not in panda.srdf.disabled
    linkpairs = {frozenset((links[a], links[b])) for a, b in pairs}
    assert (
        frozenset(("panda_link1", "panda_link5")) in linkpairs or frozenset(("panda_link0", "panda_link5")) in linkpairs
    )


def test_panda_home_is_free(panda):
    assert not bool(panda.self_collision(panda.home))


def test_planar_folding_is_self_collision(planar):
    q = torch.tensor([[0.0, 0.0], [0.0, 2.0], [0.0, np.pi - 0.05], [0.0, -np.pi + 0.05], [1.0, 3.1]])
    assert planar.self_collision(q).tolist() == [False, False, True, True, True]


def test_planar_self_collision_boundary(planar):
    q2 = torch.linspace(0, np.pi, 2001)
    hit = planar.self_collision(torch.stack([torch.zeros_like(q2), q2], 1))
    first = float(q2[hit.nonzero()[0, 0]])
    # circles 0.6 m from the elbow on both links touch when 2 * 0.6 * sin(theta / 2) = 0.4
    expected = np.pi - 2 * np.arcsin(0.4 / 1.2)
    assert abs(first - expected) < 2e-3
    assert bool(hit[q2 > expected + 2e-3].all())


def test_spheres_and_self_collision_in_one_pass(panda, planar):
    for robot in (panda, planar):
        q = robot.sample_configurations(300, torch.Generator().manual_seed(2)).double().numpy()
        s, hit = robot.spheres_and_self_collision(q)
        assert np.array_equal(s, robot.spheres(q)) and np.array_equal(hit, robot.self_collision(q))
        qt = torch.as_tensor(q).requires_grad_(True)  # the differentiable torch path agrees too
        assert torch.equal(robot.self_collision(qt), torch.as_tensor(hit))
