from .primitives import Box as Box, Circle as Circle, Cylinder as Cylinder, Pose as Pose
from .primitives import Rectangle as Rectangle, Sphere as Sphere
from .scene import Problem as Problem, Scene as Scene, load_problems as load_problems, scene_2d as scene_2d
from .voxel import voxel_downsample as voxel_downsample
from .shadow import fill_shadow as fill_shadow
