"""Datasets: the prepared-dataset format, synthetic recipes, loaders."""

from chairs_gen.data.prepared import FORMAT_VERSION, PreparedDataset, collate_samples, read_manifest
from chairs_gen.data.recipes import RECIPES, synthesize_dataset

__all__ = ["FORMAT_VERSION", "PreparedDataset", "collate_samples", "RECIPES", "read_manifest", "synthesize_dataset"]
