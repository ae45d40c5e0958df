"""FK against pinocchio, sphere Jacobians against finite differences, shapes and dtypes."""

import numpy as np
import pinocchio as pin
import pytest
import torch


def _pin_sphere_centres(robot, q):
    um = robot.urdf_model
    data = um.model.createData()
    out = []
    local = robot.sphere_local
    for qi in q:
        pin.forwardKinematics(um.model, data, qi)
        c = np.empty((robot.num_spheres, 3))
        for s, b in enumerate(robot.sphere_body.tolist()):
            M = data.oMi[b + 1]
            c[s] = M.rotation @ local[s] + M.translation
        out.append(c)
    return np.stack(out)


def test_panda_fk_matches_pinocchio(panda):
    rng = np.random.default_rng(0)
    lo, hi = panda.lower.numpy(), panda.upper.numpy()
    q = lo + rng.random((64, panda.dof)) * (hi - lo)
    ours64 = panda.spheres(q.astype(np.float64))[..., :3]
    ours32 = panda.spheres(q.astype(np.float32))[..., :3]
    ref = _pin_sphere_centres(panda, q)
    assert np.abs(ours64 - ref).max() <= 1e-9
    assert np.abs(ours32 - ref).max() <= 1e-5


def test_link_frames_match_pinocchio(panda):
    """Sphere-file centres are in the link frame: check against pinocchio's frame placements."""
    um = panda.urdf_model
    data = um.model.createData()
    q = panda.home.double().numpy()
    pin.framesForwardKinematics(um.model, data, q)
    hand = um.model.getFrameId("panda_hand")
    joint_of = {link.name: link.body for link in panda.links}
    R, t = panda.chain.forward(torch.as_tensor(q)[None])
    T_joint_link = um.T_joint_link["panda_hand"]
    ours = R[0, joint_of["panda_hand"]].numpy() @ T_joint_link[:3, 3] + t[0, joint_of["panda_hand"]].numpy()
    assert np.allclose(ours, data.oMf[hand].translation, atol=1e-9)


def test_planar_fk_is_analytic(planar):
    q = np.array([[0.3, -1.1]])
    s = planar.spheres(q)[0]
    tip = s[-1, :2]
    expected = 3 * np.array([np.cos(0.3), np.sin(0.3)]) + 3 * np.array([np.cos(0.3 - 1.1), np.sin(0.3 - 1.1)])
    assert np.allclose(tip, expected, atol=1e-12)
    assert s.shape == (32, 3) and np.allclose(s[:, 2], 0.2)


@pytest.mark.parametrize("name", ["panda", "planar2"])
def test_sphere_jacobian_finite_differences(name, panda, planar):
    robot = panda if name == "panda" else planar
    rng = np.random.default_rng(1)
    lo, hi = robot.lower.numpy(), robot.upper.numpy()
    q = lo + rng.random((5, robot.dof)) * (hi - lo)
    J = robot.sphere_jacobian(q)  # (B, S, dim, dof)
    eps = 1e-6
    for k in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[k] = eps
        fd = (robot.spheres(q + dq)[..., :-1] - robot.spheres(q - dq)[..., :-1]) / (2 * eps)
        assert np.abs(J[..., k] - fd).max() < 1e-7


def test_sphere_jacobian_matches_autograd(panda):
    q = panda.home.double().clone().requires_grad_(True)
    J = panda.sphere_jacobian(q.detach())  # (S, 3, dof)
    auto = torch.autograd.functional.jacobian(lambda x: panda.spheres(x)[:, :3], q)
    assert torch.allclose(J, auto, atol=1e-10)


def test_types_and_shapes(panda):
    q = panda.home
    s = panda.spheres(q)
    assert isinstance(s, torch.Tensor) and s.shape == (panda.num_spheres, 4) and s.dtype == torch.float32
    sb = panda.spheres(q.double()[None].repeat(3, 1))
    assert sb.shape == (3, panda.num_spheres, 4) and sb.dtype == torch.float64
    sn = panda.spheres(q.numpy())
    assert isinstance(sn, np.ndarray) and sn.dtype == np.float32
    assert isinstance(panda.self_collision(q.numpy()), np.bool_ | np.ndarray)
    assert panda.self_collision(q[None]).shape == (1,)


def test_panda_description(panda):
    assert panda.name == "panda" and panda.dof == 7 and panda.workspace_dim == 3
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert abs(float(panda.upper[3]) - (-0.0698)) < 1e-6
    assert not bool(panda.within_limits(torch.zeros(7)))
    assert bool(panda.within_limits(panda.home))
    assert panda.workspace_bounds.shape == (2, 3)
    assert panda.sphere_link.shape == (panda.num_spheres,)
    assert panda.num_spheres <= 70


def test_planar_description(planar):
    assert planar.dof == 2 and planar.workspace_dim == 2
    assert torch.allclose(planar.lower, torch.full((2,), -np.pi)) and torch.allclose(
        planar.upper, torch.full((2,), np.pi)
    )
    b = planar.workspace_bounds
    assert b.shape == (2, 2) and bool((b[0] <= -6.2).all()) and bool((b[1] >= 6.2).all())


def test_workspace_bounds_contain_every_sphere(panda):
    q = panda.sample_configurations(5000, torch.Generator().manual_seed(0))
    s = panda.spheres(q)
    lo, hi = panda.workspace_bounds
    assert bool(((s[..., :3] - s[..., 3:]) >= lo).all()) and bool(((s[..., :3] + s[..., 3:]) <= hi).all())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_kernel_matches_torch_path(panda, planar, dtype):
    for robot in (panda, planar):
        q = robot.sample_configurations(257, torch.Generator().manual_seed(5)).to(dtype)
        fast = robot.spheres(q)  # no grad needed: compiled kernel
        slow = robot.spheres(q.clone().requires_grad_(True)).detach()  # torch path
        assert fast.dtype == dtype and torch.allclose(fast, slow, atol=1e-5 if dtype == torch.float32 else 1e-12)


def test_spheres_are_differentiable(panda):
    q = panda.home.clone().requires_grad_(True)
    panda.spheres(q)[:, :3].sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_kernel_cache_is_keyed_by_kernel_source():
    import os

    import numba

    from cssdf._numba_cache import kernel_digest

    d = kernel_digest()
    assert len(d) == 16 and d == kernel_digest()
    if not os.environ.get("NUMBA_CACHE_DIR"):
        assert numba.config.CACHE_DIR.endswith(d)


def test_every_compiled_module_keys_the_kernel_cache(tmp_path, monkeypatch):
    """numba checks only a kernel's own file; the digest covers every module that imports numba, and an
    edit to any one of them changes it."""
    from pathlib import Path

    import cssdf
    from cssdf import _numba_cache

    root = Path(cssdf.__file__).parent
    sources = {str(f.relative_to(root)) for f in _numba_cache.kernel_sources()}
    assert {
        "robots/_fk_kernels.py",
        "field/engines/kernel.py",
        "field/rules/culling.py",
        "groundtruth/_drivers.py",
    } <= sources
    edited = tmp_path / "robots" / "_fk_kernels.py"
    edited.parent.mkdir()
    edited.write_text((root / "robots" / "_fk_kernels.py").read_text() + "\n# edited\n")
    real, before = _numba_cache.kernel_sources, _numba_cache.kernel_digest()
    monkeypatch.setattr(
        _numba_cache, "kernel_sources", lambda: [edited if p.name == "_fk_kernels.py" else p for p in real()]
    )
    assert _numba_cache.kernel_digest() != before


def test_public_spheres_take_the_compiled_path_without_a_gradient(panda, monkeypatch):
    """Numpy input, a tensor without grad, and a grad-requiring tensor under torch.no_grad() all go to the
    kernel (the torch path's ``_packed`` is never called); a gradient-tracking call goes to torch."""
    q = panda.sample_configurations(100, torch.Generator().manual_seed(6))
    ref = panda.spheres(q.clone().requires_grad_(True)).detach()
    calls = []
    real = panda._packed
    monkeypatch.setattr(panda, "_packed", lambda qq: calls.append(1) or real(qq))
    qg = q.clone().requires_grad_(True)
    with torch.no_grad():
        outs = [panda.spheres(q), torch.as_tensor(panda.spheres(q.numpy())), panda.spheres(qg)]
    assert not calls
    for o in outs:
        assert torch.allclose(o, ref, atol=1e-5)
    panda.spheres(qg)
    assert calls
