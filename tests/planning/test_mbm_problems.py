"""MotionBenchMaker's problems: goals at their query pose, free by the exact checker, the scene rebuilt from
the problem file; the queries' poses follow MotionBenchMaker's ``T_object @ offset @ ee_offset^-1``."""

import numpy as np
import pytest

import cssdf
from cssdf.errors import UnknownBenchmarkError
from cssdf.planning.mbm_problems import make_mbm_problems
from cssdf.scenes import read_problems, write_problems
from cssdf.scenes.motion_bench_maker import TIP_FRAME, MBMConfig, sample_scene


@pytest.fixture(scope="module")
def field():
    return cssdf.load_field("panda")


def test_problems_reach_their_query_and_round_trip(field, tmp_path, panda_checker):
    problems = make_mbm_problems(field, "table_under_pick", 2, seed=5)
    for p in problems:
        pose = p.goal_pose
        for g in p.goals:
            T = field.robot.frame_pose(g, TIP_FRAME)
            assert np.linalg.norm(T[:3, 3] - pose["position_xyz"]) <= max(pose["position_tol"], 5e-5) + 1e-9
            assert not bool(panda_checker.scene_collision(g, p.scene)) and not bool(panda_checker.self_collision(g))
        assert not bool(panda_checker.scene_collision(p.start, p.scene))
        assert p.group == "table_under_pick" and p.source["motion_bench_maker"] == "table_under_pick"
    path = tmp_path / "mbm.json"
    write_problems(problems, path)
    back = read_problems(path)
    for a, b in zip(problems, back):
        assert a.name == b.name and np.array_equal(a.goals, b.goals) and np.array_equal(a.start, b.start)
        assert [o.pose.position.tolist() for o in a.scene.obstacles] == [
            o.pose.position.tolist() for o in b.scene.obstacles
        ]
        assert np.array_equal(a.points(), b.points())


def test_query_pose_is_object_times_offset_times_inverse_ee_offset():
    cfg = MBMConfig.load("bookshelf_small")
    scene, objects = sample_scene("bookshelf_small", 0, 0)
    q = cfg.goal_queries[0]
    got = {p.name: p for p in cfg.goal_poses(objects)}
    for name in q.objects:
        T = objects[name] @ q.offset.matrix @ np.linalg.inv(cfg.ee_offset.matrix)
        assert np.allclose(got[f"{name}_{q.tag}"].pose.matrix, T)
    assert {o.name for o in scene.obstacles} >= set(objects)
    with pytest.raises(UnknownBenchmarkError, match="shipped: bookshelf_small"):
        MBMConfig.load("kitchen")


def test_the_variation_moves_the_scene_within_its_bounds():
    cfg = MBMConfig.load("table_pick")
    nominal = {oid: (cfg.base_offset @ prims[0].pose).position for oid, prims in cfg.objects}
    world = next(v for v in cfg.variations if "World" in v.names)
    for s in range(20):
        _, objects = sample_scene("table_pick", 1, s)
        # the table top moves only with the world: within the world's bounds, about the base
        shift = objects["table_top"][:3, 3] - nominal["table_top"]
        assert abs(shift[2]) <= world.position[2] + 1e-12
