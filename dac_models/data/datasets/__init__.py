"""Dataset adapters: each reads one published layout and yields :class:`~dac_models.data.Sample`."""

from . import _builtin  # noqa: F401  (registers the built-in adapters)
from .base import DatasetAdapter, create_dataset, dataset_class, list_datasets, register_dataset
from .driving import DDADDataset, IntrinsicsJsonDataset, LyftDataset, camera_from_K
from .folder import CamgeoFolderDataset, write_camgeo_folder
from .omnidata import (
    HM3DDataset,
    HypersimDataset,
    OmnidataDataset,
    TaskonomyDataset,
    omnidata_camera,
    omnidata_rotation,
)
from .synthetic import SyntheticDataset

__all__ = [
    "DatasetAdapter",
    "create_dataset",
    "dataset_class",
    "list_datasets",
    "register_dataset",
    "OmnidataDataset",
    "HM3DDataset",
    "TaskonomyDataset",
    "HypersimDataset",
    "omnidata_camera",
    "omnidata_rotation",
    "IntrinsicsJsonDataset",
    "DDADDataset",
    "LyftDataset",
    "camera_from_K",
    "CamgeoFolderDataset",
    "write_camgeo_folder",
    "SyntheticDataset",
]
