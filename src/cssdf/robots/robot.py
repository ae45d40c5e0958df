"""``Robot``: a serial arm's joint space and its geometry as collision spheres."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from .._arrays import as_configurations, check_count
from ..errors import InvalidInputError, RobotModelError
from ._fast_spheres import pairs_overlap_kernel, sphere_kernel, sphere_kernel_serial
from .chain import Chain
from .cspace import CSpace
from .frames import Frame, default_tool_frame, link_frames, resolve_frame
from .kinematic_arrays import KinematicArrays


@dataclass(frozen=True)
class LinkInfo:
    """A rigid link: its name and the chain joint that carries it (-1: fixed to the base)."""

    name: str
    body: int


@dataclass(frozen=True)
class RobotDescription:
    """Where a robot came from, for provenance (checkpoints and datasets record it)."""

    urdf: str | None = None
    srdf: str | None = None
    spheres: str | None = None
    spheres_sha256: str = ""
    locked_joints: dict[str, float] = field(default_factory=dict)


def check_robot(meta: dict, robot, where: str) -> None:
    """What a robot's name and sphere-file hash were recorded for (a checkpoint's or a dataset's ``meta``:
    ``robot``, ``spheres_sha256``) is valid only for a robot with the same name and the same sphere file."""
    name, sha = meta.get("robot"), meta.get("spheres_sha256")
    if name != robot.name or sha != robot.description.spheres_sha256:
        raise RobotModelError(
            f"{where} was trained for robot '{name}' (sphere file {str(sha)[:12]}), "
            f"not for '{robot.name}' (sphere file {robot.description.spheres_sha256[:12]})"
        )


class Robot:
    """A robot's joint space and sphere geometry, batched and differentiable in torch.

    Shapes: ``q`` is ``(dof,)`` or ``(B, dof)``; spheres are ``(B, S, dim + 1)`` (centre, radius) in the
    base frame; ``dim`` is ``workspace_dim`` (2 for planar arms: the xy-plane of the chain).
    """

    def __init__(
        self,
        name: str,
        chain: Chain,
        links: list[LinkInfo],
        lower: np.ndarray,
        upper: np.ndarray,
        sphere_link: np.ndarray,
        sphere_local: np.ndarray,
        sphere_radius: np.ndarray,
        self_collision_pairs: np.ndarray,
        home: np.ndarray,
        workspace_dim: int = 3,
        workspace_margin: float = 0.1,
        description: RobotDescription | None = None,
        urdf_model=None,
        srdf=None,
        frames: dict[str, Frame] | None = None,
        tool_frame: str | None = None,
    ) -> None:
        """``urdf_model`` (``urdf.UrdfModel``: pinocchio model and collision geometry, what the exact
        checker judges against) and ``srdf`` (``srdf.Srdf``) for robots read from URDF; None otherwise.
        ``frames``: the named frames a pose can refer to (default: the links'); ``tool_frame`` the one a
        pose goal means when it names none (robots/frames.py)."""
        dof = chain.dof
        if lower.shape != (dof,) or upper.shape != (dof,) or home.shape != (dof,):
            raise RobotModelError(f"robot '{name}': joint limits and home must have shape ({dof},)")
        if np.any(lower > upper):
            raise RobotModelError(f"robot '{name}': a lower joint limit exceeds its upper limit")
        if workspace_dim not in (2, 3):
            raise RobotModelError(f"robot '{name}': workspace_dim must be 2 or 3, got {workspace_dim}")
        if len(sphere_radius) == 0 or np.any(sphere_radius <= 0):
            raise RobotModelError(f"robot '{name}': needs at least one sphere, all with positive radius")
        self.name = name
        self.chain = chain
        self.dof = dof
        self.joint_names = [j.name for j in chain.joints]
        self.links = list(links)
        self.link_names = [link.name for link in links]
        self.workspace_dim = workspace_dim
        self.description = description or RobotDescription()
        self.urdf_model = urdf_model
        self.srdf = srdf
        self.lower = torch.as_tensor(lower, dtype=torch.float32)
        self.upper = torch.as_tensor(upper, dtype=torch.float32)
        self.home = torch.as_tensor(home, dtype=torch.float32)
        self.sphere_link = torch.as_tensor(sphere_link, dtype=torch.long)
        self.sphere_body = torch.as_tensor([links[i].body for i in sphere_link], dtype=torch.long)
        self.sphere_radius = torch.as_tensor(sphere_radius, dtype=torch.float32)
        self.self_collision_pairs = torch.as_tensor(self_collision_pairs, dtype=torch.long).reshape(-1, 2)
        self.sphere_local = np.asarray(sphere_local, dtype=np.float64).copy()  # (S, 3) in the body's joint frame
        self.sphere_local.setflags(write=False)
        self.frames = dict(frames) if frames else link_frames(self.links)
        self.tool_frame = tool_frame or default_tool_frame(name, self.frames, self.links, dof)
        if self.tool_frame not in self.frames:
            raise RobotModelError(f"robot '{name}': tool frame '{self.tool_frame}' is not one of its frames")
        self._cache: dict[tuple[torch.dtype, torch.device], tuple[torch.Tensor, ...]] = {}
        self.workspace_bounds = self._workspace_bounds(workspace_margin)
        self.cspace = CSpace.of(
            self.lower.double().numpy(), self.upper.double().numpy(), self.workspace_bounds[1].double().numpy()
        )  # limits, extended box, cap, virtual point

    # ----------------------------------------------------------------- geometry
    @property
    def num_spheres(self) -> int:
        return int(self.sphere_radius.shape[0])

    def _constants(self, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, ...]:
        """``L (4 (J + 1) + 1, S)``: column s holds sphere s's homogeneous local centre in its body's
        rows, and its radius in the last row.

        With ``T (B, 4, 4 (J + 1) + 1)`` = every body's ``[R | t]`` side by side (body 0: the fixed
        base) in rows 0-2 and a one in the last column of row 3, one GEMM ``T @ L`` gives centres and
        radii ``(B, 4, S)`` at once.
        """
        key = (dtype, device)
        if key not in self._cache:
            S, J = self.num_spheres, self.dof
            L = np.zeros((4 * (J + 1) + 1, S))
            rows = 4 * (self.sphere_body.numpy() + 1)
            for k in range(3):
                L[rows + k, np.arange(S)] = self.sphere_local[:, k]
            L[rows + 3, np.arange(S)] = 1.0
            L[-1] = self.sphere_radius.numpy()
            self._cache[key] = (
                torch.as_tensor(L, dtype=dtype, device=device),
                self.sphere_radius.to(dtype=dtype, device=device),
            )
        return self._cache[key]

    def _packed(self, q: torch.Tensor) -> torch.Tensor:
        """``(B, 4, S)``: rows 0-2 sphere centres in the base frame, row 3 radii."""
        L = self._constants(q.dtype, q.device)[0]
        B, J = q.shape[0], self.dof
        Rs, ts = self.chain.forward_list(q)
        T = q.new_empty(B, 4, 4 * (J + 1) + 1)
        T[:, :, :4] = self._eye34(q)  # the base body, and zeros of row 3
        T[:, :3, -1] = 0.0
        T[:, 3, 4:] = 0.0
        T[:, 3, -1] = 1.0
        for j, (R, t) in enumerate(zip(Rs, ts)):
            T[:, :3, 4 * (j + 1) : 4 * (j + 1) + 3] = R
            T[:, :3, 4 * (j + 1) + 3] = t
        return (T.reshape(B * 4, -1) @ L).reshape(B, 4, -1)

    @staticmethod
    def _eye34(q: torch.Tensor) -> torch.Tensor:
        return (
            torch.eye(4, dtype=q.dtype, device=q.device)[:, :4]
            * torch.tensor([1.0, 1, 1, 0], dtype=q.dtype, device=q.device)[:, None]
        )

    def _centres(self, q: torch.Tensor) -> torch.Tensor:
        """``q: (B, dof)`` -> sphere centres ``(B, S, 3)`` in the base frame."""
        return self._packed(q)[:, :3].transpose(1, 2)

    def spheres(self, q: Any) -> Any:
        """Sphere centres and radii ``(B, S, dim + 1)`` (or ``(S, dim + 1)`` for ``q: (dof,)``).

        Without a gradient to track (numpy input, or a CPU tensor that does not require grad) a compiled
        kernel answers; otherwise the torch path, differentiable in ``q``, does.
        """
        qt, kind = as_configurations(q, self.dof)
        return kind.out(self._spheres(qt))

    def _spheres(self, q: torch.Tensor) -> torch.Tensor:
        out = self.spheres_3d(q)
        return out[..., [0, 1, 3]] if self.workspace_dim == 2 else out

    def spheres_3d(self, q: torch.Tensor) -> torch.Tensor:
        """``q (B, dof)`` tensor (trusted: no validation, the hot path's call) -> ``(B, S, 4)``: 3-D
        centres whatever the workspace dimension (a planar robot's z = 0) and radii; the compiled
        kernel without a gradient to track, else the differentiable torch path."""
        if q.device.type == "cpu" and not (q.requires_grad and torch.is_grad_enabled()):
            return self._spheres_compiled(q)
        return self._packed(q).transpose(1, 2)  # differentiable torch path

    def _spheres_compiled(self, q: torch.Tensor) -> torch.Tensor:
        """``(B, S, 4)`` from the numba kernel (no autograd; same numbers as the torch path)."""
        dt = np.float64 if q.dtype == torch.float64 else np.float32
        key = ("compiled", dt)
        if key not in self._cache:
            self._cache[key] = KinematicArrays.from_robot(self, dt)
        qn = np.ascontiguousarray(q.detach().numpy())
        out = np.empty((qn.shape[0], self.num_spheres, 4), dtype=dt)
        (sphere_kernel if qn.shape[0] >= 64 else sphere_kernel_serial)(qn, self._cache[key], out)
        return torch.from_numpy(out)

    def sphere_jacobian(self, q: Any) -> Any:
        """Analytic Jacobian of the sphere centres: ``(B, S, dim, dof)`` (``(S, dim, dof)`` unbatched)."""
        qt, kind = as_configurations(q, self.dof)
        return kind.out(self._sphere_jacobian(qt))

    def _sphere_jacobian(self, q: torch.Tensor) -> torch.Tensor:
        R, t = self.chain.forward(q)
        centres = self._centres(q)  # (B, S, 3)
        axes_w = torch.einsum("bjkl,jl->bjk", R, self.chain.axes(q.dtype, q.device))  # (B, J, 3)
        moves = self.moves_mask(q.device)  # (S, J) bool
        lever = centres[:, :, None, :] - t[:, None, :, :]  # (B, S, J, 3)
        revolute = torch.tensor([j.kind == "revolute" for j in self.chain.joints], device=q.device)
        cols = torch.where(
            revolute[None, None, :, None],
            torch.linalg.cross(axes_w[:, None].expand_as(lever), lever, dim=-1),
            axes_w[:, None].expand_as(lever),
        )
        cols = cols * moves[None, :, :, None].to(q.dtype)
        return cols[..., : self.workspace_dim].transpose(-1, -2)

    def moves_mask(self, device: torch.device | None = None) -> torch.Tensor:
        """``(S, dof)`` bool: joint j moves sphere s (j is an ancestor of the sphere's body)."""
        A = self.chain.ancestors()  # (J, J)
        bodies = self.sphere_body.numpy()
        mask = np.zeros((self.num_spheres, self.dof), dtype=bool)
        fixed = bodies >= 0
        mask[fixed] = A[bodies[fixed]]
        return torch.as_tensor(mask, device=device)

    def frame_pose(self, q: Any, frame: str | None = None) -> np.ndarray:
        """``q (dof,) | (B, dof)`` -> the frame's pose in the base frame, ``(4, 4) | (B, 4, 4)`` float64
        (``frame``: a name of ``frames``; None: ``tool_frame``)."""
        f = resolve_frame(self, frame)
        qt, kind = as_configurations(q, self.dof)
        B = qt.shape[0]
        T = np.tile(f.placement, (B, 1, 1))
        if f.body >= 0:
            R, t = self.chain.forward(qt.double())
            Rb, tb = R[:, f.body].numpy(), t[:, f.body].numpy()
            T[:, :3, :3] = Rb @ f.placement[:3, :3]
            T[:, :3, 3] = np.einsum("bij,j->bi", Rb, f.placement[:3, 3]) + tb
        return T[0] if kind.squeeze else T

    # ----------------------------------------------------------------- collisions and limits
    def self_collision(self, q: Any) -> Any:
        """``(B,)`` bool: some checked sphere pair overlaps (``self_collision_pairs``)."""
        qt, kind = as_configurations(q, self.dof)
        return kind.out(self._self_collision(qt))

    def spheres_and_self_collision(self, q: Any) -> tuple[Any, Any]:
        """``spheres(q)`` and ``self_collision(q)`` from one forward-kinematics pass."""
        qt, kind = as_configurations(q, self.dof)
        s3 = self.spheres_3d(qt)
        s = s3[..., [0, 1, 3]] if self.workspace_dim == 2 else s3
        return kind.out(s), kind.out(self._pairs_overlap(s3))

    def _self_collision(self, q: torch.Tensor) -> torch.Tensor:
        return self._pairs_overlap(self.spheres_3d(q))

    def _pairs_overlap(self, s: torch.Tensor) -> torch.Tensor:
        """``s: (B, S, 4)`` (3-D centres, radii) -> ``(B,)`` some checked pair overlaps."""
        if self.self_collision_pairs.numel() == 0:
            return torch.zeros(s.shape[0], dtype=torch.bool, device=s.device)
        if s.device.type == "cpu" and not s.requires_grad:
            out = np.empty(s.shape[0], dtype=np.bool_)
            pairs_overlap_kernel(np.ascontiguousarray(s.numpy()), self.self_collision_pairs.numpy(), out)
            return torch.from_numpy(out)
        i, j = self.self_collision_pairs[:, 0].to(s.device), self.self_collision_pairs[:, 1].to(s.device)
        gap = torch.linalg.vector_norm(s[:, i, :3] - s[:, j, :3], dim=-1) - (s[:, i, 3] + s[:, j, 3])
        return (gap < 0).any(-1)

    def within_limits(self, q: Any) -> Any:
        """``(B,)`` bool: every joint inside ``[lower, upper]``."""
        qt, kind = as_configurations(q, self.dof)
        lo, hi = self.lower.to(qt), self.upper.to(qt)
        return kind.out(((qt >= lo) & (qt <= hi)).all(-1))

    def sample_configurations(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(n, dof)`` float32 configurations drawn uniformly inside the joint limits (``n >= 0``)."""
        check_count("n", n, 0)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise InvalidInputError(f"generator must be a torch.Generator or None, got {type(generator).__name__}")
        u = torch.rand(int(n), self.dof, generator=generator)
        return self.lower + u * (self.upper - self.lower)

    # ----------------------------------------------------------------- workspace
    def _workspace_bounds(self, margin: float) -> torch.Tensor:
        """A box certainly containing every sphere in every configuration, plus ``margin``.

        A point of a body moves on a sphere about each upstream revolute joint's origin, so its distance
        from the first moving joint's origin is at most the sum of the joint offsets on the way, plus
        its offset from its own joint and its radius (prismatic travel adds its range).
        """
        roots = [i for i, j in enumerate(self.chain.joints) if j.parent < 0]
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        r = self.sphere_radius.numpy().astype(np.float64)
        bodies = self.sphere_body.numpy()
        fixed = bodies < 0
        if fixed.any():
            lo = np.minimum(lo, (self.sphere_local[fixed] - r[fixed, None]).min(0))
            hi = np.maximum(hi, (self.sphere_local[fixed] + r[fixed, None]).max(0))
        reach = self._reach_from_root()
        for root in roots:
            origin = self.chain.joints[root].T_parent_joint[:3, 3]
            mine = (bodies >= 0) & (self._root_of(bodies) == root)
            if mine.any():
                R = float((reach[bodies[mine]] + np.linalg.norm(self.sphere_local[mine], axis=1) + r[mine]).max())
                lo = np.minimum(lo, origin - R)
                hi = np.maximum(hi, origin + R)
        box = np.stack([lo - margin, hi + margin])[:, : self.workspace_dim]
        return torch.as_tensor(box, dtype=torch.float32)

    def _reach_from_root(self) -> np.ndarray:
        reach = np.zeros(self.dof)
        for i, j in enumerate(self.chain.joints):
            if j.parent >= 0:
                reach[i] = reach[j.parent] + np.linalg.norm(j.T_parent_joint[:3, 3])
            if j.kind == "prismatic":
                reach[i] += max(abs(float(self.lower[i])), abs(float(self.upper[i])))
        return reach

    def _root_of(self, bodies: np.ndarray) -> np.ndarray:
        root = np.arange(self.dof)
        for i, j in enumerate(self.chain.joints):
            if j.parent >= 0:
                root[i] = root[j.parent]
        return root[bodies]

    def summary(self) -> str:
        lines = [
            f"robot {self.name}: {self.dof} joints, {self.num_spheres} spheres on {len(self.links)} links, "
            f"{self.self_collision_pairs.shape[0]} checked self-collision sphere pairs",
            f"  workspace {self.workspace_dim}-D, bounds lower {self.workspace_bounds[0].tolist()} "
            f"upper {self.workspace_bounds[1].tolist()}",
        ]
        for name, lo, hi, h in zip(self.joint_names, self.lower.tolist(), self.upper.tolist(), self.home.tolist()):
            lines.append(f"  {name:<24s} [{lo:+.4f}, {hi:+.4f}]  home {h:+.4f}")
        lines.append(f"  tool frame {self.tool_frame}; frames (cssdf.ik's frame=): {', '.join(self.frames)}")
        if self.description.urdf:
            lines.append(f"  urdf {self.description.urdf}")
        if self.description.spheres:
            lines.append(f"  spheres {self.description.spheres} (sha256 {self.description.spheres_sha256[:12]})")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, dof={self.dof}, spheres={self.num_spheres})"


def sphere_pairs(
    sphere_link: np.ndarray,
    links: list[LinkInfo],
    chain: Chain,
    disabled_links: set[frozenset[str]],
) -> np.ndarray:
    """Sphere index pairs to check for self-collision.

    Excluded: spheres on the same rigid body (they never move relative to each other), on adjacent bodies
    (parent/child joints, always touching at the joint), and on link pairs the SRDF disables.
    """
    body = np.array([links[i].body for i in sphere_link])
    names = [links[i].name for i in sphere_link]
    parent = {i: j.parent for i, j in enumerate(chain.joints)}
    parent[-1] = -2
    ii, jj = np.triu_indices(len(sphere_link), k=1)
    keep = []
    for a, b in zip(ii, jj):
        ba, bb = body[a], body[b]
        if ba == bb or parent[ba] == bb or parent[bb] == ba:
            continue
        if frozenset((names[a], names[b])) in disabled_links:
            continue
        keep.append((a, b))
    return np.asarray(keep, dtype=np.int64).reshape(-1, 2)
