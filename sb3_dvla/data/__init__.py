"""Demonstration datasets: Minari collection and chunked SFT samples."""

from sb3_dvla.data.collect import CollectResult, collect_demos, default_dataset_id
from sb3_dvla.data.samples import ChunkSamples, chunk_episode, load_chunk_samples

__all__ = [
    "ChunkSamples",
    "CollectResult",
    "chunk_episode",
    "collect_demos",
    "default_dataset_id",
    "load_chunk_samples",
]
