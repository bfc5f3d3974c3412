"""Imports every built-in format module (registration order = sniffing order)."""

from . import _basalt, _colmap, _dac, _kalibr, _native, _nerfstudio, _opencv, _orbslam, _ros, _vins  # noqa: F401
