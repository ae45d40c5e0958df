"""The exact checker: hand-made cases and agreement with the (conservative) sphere model."""

import numpy as np
import torch

from cssdf.geometry.checker import ExactChecker
from cssdf.scenes import Box, Circle, Pose, Rectangle, Scene, Sphere, scene_2d

from ..conftest import BENCH, shipped_data


def test_home_free_and_folded_self_collision(panda, panda_checker):
    assert not bool(panda_checker.self_collision(panda.home))
    folded = panda.home.clone()
    folded[1], folded[3], folded[5] = 1.7, -3.0, 0.0  # forearm and hand swung into the upper arm / base
    hit = panda_checker.self_collision(torch.stack([panda.home, folded]))
    assert hit.tolist() == [False, True]
    assert bool(panda.self_collision(folded))


def test_points_inside_the_arm(panda, panda_checker):
    import pinocchio as pin

    um = panda.urdf_model
    data = um.model.createData()
    pin.framesForwardKinematics(um.model, data, panda.home.double().numpy())
    hand = data.oMf[um.model.getFrameId("panda_hand")].translation
    far = np.array([2.0, 2.0, 2.0])
    assert panda_checker.points_collision(panda.home, np.stack([far])).tolist() is False or not bool(
        panda_checker.points_collision(panda.home, far[None])
    )
    assert bool(panda_checker.points_collision(panda.home, np.stack([far, hand + [0, 0, 0.03]])))


def test_scene_collision_and_distance(panda, panda_checker):
    box_free = Scene((Box(np.array([0.2, 0.2, 0.2]), Pose(np.array([0.0, 0.8, 0.3]))),))
    d = float(panda_checker.min_distance(panda.home, box_free))
    assert d > 0.05 and not bool(panda_checker.scene_collision(panda.home, box_free))
    # a sphere around the hand: collision, negative distance (penetration depth)
    hand_centre = panda.spheres(panda.home)[panda.sphere_link == panda.link_names.index("panda_hand")][:, :3].mean(0)
    ball = Scene((Sphere(0.05, Pose(hand_centre.double().numpy())),))
    assert bool(panda_checker.scene_collision(panda.home, ball))
    assert float(panda_checker.min_distance(panda.home, ball)) < 0


def test_distance_is_consistent_with_spheres(panda, panda_checker):
    """Spheres contain the hulls: sphere clearance <= mesh clearance, and mesh contact implies sphere contact.

    (Under penetration the per-sphere depths do not bound the union's depth, so only signs are compared.)
    """
    scene = Scene.from_problem(
        shipped_data(BENCH / "motion_bench_maker" / "configs" / "problems" / "bookshelf_small_panda.yaml")
    )
    q = panda.sample_configurations(100, torch.Generator().manual_seed(3))
    mesh = panda_checker.min_distance(q, scene)
    s = panda.spheres(q).double()
    sph = torch.as_tensor(scene.sdf(s[..., :3].reshape(-1, 3))).reshape(100, -1) - s[..., 3]
    sph = sph.min(-1).values
    free = mesh > 0
    assert bool((sph[free] <= mesh[free] + 1e-6).all())
    assert bool((sph[~free] < 0).all())
    assert torch.equal(panda_checker.scene_collision(q, scene), mesh < 0)


def test_sphere_model_is_conservative_for_self_collision(panda, panda_checker):
    """20 000 uniform configurations: every mesh self-collision is a sphere self-collision."""
    q = panda.sample_configurations(20000, torch.Generator().manual_seed(0))
    mesh = panda_checker.self_collision(q)
    sph = panda.self_collision(q)
    assert int((mesh & ~sph).sum()) == 0
    assert 0.01 < float(mesh.float().mean()) < 0.5  # the test sees real collisions
    false_alarm = float((sph & ~mesh).sum()) / float((~mesh).sum())
    assert false_alarm < 0.15


def test_points_inside_mesh_are_inside_spheres(panda, panda_checker):
    g = torch.Generator().manual_seed(1)
    q = panda.sample_configurations(100, g)
    S = panda.spheres(q)
    idx = torch.randint(0, panda.num_spheres, (100, 400), generator=g)
    c = torch.gather(S, 1, idx[..., None].expand(-1, -1, 4))
    pts = c[..., :3] + torch.randn(100, 400, 3, generator=g) * c[..., 3:] * 0.8
    inside_total = 0
    for i in range(100):
        inside = panda_checker.points_inside(q[i], pts[i])
        in_sphere = (torch.linalg.vector_norm(pts[i][:, None] - S[i][None, :, :3], dim=-1) <= S[i][None, :, 3]).any(1)
        assert not bool((inside & ~in_sphere).any())
        inside_total += int(inside.sum())
    assert inside_total > 1000


def test_planar_checker_is_analytic(planar):
    ck = ExactChecker(planar)
    q = np.array([[0.0, 0.0], [np.pi / 2, 0.0]])
    wall = scene_2d([Rectangle(np.array([4.0, 0.0]), np.array([0.5, 0.5]))])
    d = ck.min_distance(q, wall)
    assert np.allclose(d[0], -0.45)  # tip circle at x = 6, radius 0.2; the wall spans x in [3.75, 4.25]
    assert d[1] > 1.0
    assert ck.scene_collision(q, wall).tolist() == [True, False]
    assert ck.points_collision(q, np.array([[5.0, 0.1]])).tolist() == [True, False]
    disc = scene_2d([Circle(np.array([0.0, 6.5]), 0.2)])
    assert np.allclose(ck.min_distance(q[1], disc), 0.1)
    assert ck.self_collision(np.array([0.0, 3.0])) and not ck.self_collision(np.array([0.0, 1.0]))


def test_demo_starts_are_free_by_the_mesh_checker(panda, demo_problems):
    """The robot's mount (the links no joint moves) is not checked against obstacles unless asked
    (MoveIt's allowed-collision convention): the demo's stand touches the base link's mesh."""
    mount_free, strict = ExactChecker(panda), ExactChecker(panda, fixed_links=True)
    for pr in demo_problems:
        assert not bool(mount_free.scene_collision(pr.start, pr.scene)), pr.name
        assert float(mount_free.min_distance(pr.start, pr.scene)) > 0.05
        assert bool(strict.scene_collision(pr.start, pr.scene))  # the stand touches the base link's mesh
        cloud = pr.scene.point_cloud(0.03)
        assert not bool(mount_free.points_collision(pr.start, cloud))


def test_points_inside_a_large_cloud_is_the_brute_force_answer(panda, panda_checker, monkeypatch):
    """A cloud above BALL_FROM points is cut to each hull's bounding ball first: the same answer as every
    point against every hull, on a cloud through the arm's reach."""
    import cssdf.geometry.checker as checker_module

    rng = np.random.default_rng(4)
    q = panda.sample_configurations(6, torch.Generator().manual_seed(4)).double().numpy()
    near = panda.spheres(q).reshape(-1, 4)[:, :3]
    pts = np.concatenate([near + rng.normal(0, 0.05, near.shape), rng.uniform(-0.9, 0.9, (3000, 3))])
    assert len(pts) > checker_module.BALL_FROM
    fast = np.asarray(panda_checker.points_inside(q, pts))
    monkeypatch.setattr(checker_module, "BALL_FROM", 10**9)
    slow = np.asarray(panda_checker.points_inside(q, pts))
    assert fast.any() and np.array_equal(fast, slow)


def test_a_scene_moved_in_place_is_seen(panda, panda_checker):
    """The checker keeps the last scene's geometry model; the same Scene object with a box moved (its pose
    array edited in place) must be checked where the box now is."""
    q = panda.home.double().numpy()[None]
    hand = panda.frame_pose(q[0])[:3, 3]
    box = Box(np.full(3, 0.1), Pose(np.array([2.0, 0.0, 0.0])), "box")
    scene = Scene((box,), 3, "moving")
    assert not bool(np.asarray(panda_checker.scene_collision(q, scene))[0])
    box.pose.position[:] = hand
    assert bool(np.asarray(panda_checker.scene_collision(q, scene))[0])
