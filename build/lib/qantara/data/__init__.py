"""Dataset layer: HDF5 writer and validator, the windowed clip dataset, normalisation."""

from .hdf5 import DatasetError, EpisodeWriter, describe, validate

__all__ = ["DatasetError", "EpisodeWriter", "describe", "validate"]
