from .primitives import Box as Box, Circle as Circle, Cylinder as Cylinder, Pose as Pose
from .primitives import Rectangle as Rectangle, Sphere as Sphere
from .scene import Scene as Scene, scene_2d as scene_2d
from .problem import Problem as Problem, load_problems as load_problems
from .problem import read_problems as read_problems, write_problems as write_problems
from .voxel import voxel_downsample as voxel_downsample
from .shadow import fill_shadow as fill_shadow
