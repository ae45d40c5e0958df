"""The paper's data pipeline: sampling strategies, labels, sharded generation, a torch Dataset."""

from .dataset import ShardDataset as ShardDataset
from .generate import GenerateConfig as GenerateConfig, generate as generate, load_shard as load_shard
