"""Which pip extra of ``camgeo-dac`` installs an optional module: the one table of it.

camgeo needs NumPy alone; everything else comes with an extra of ``pyproject.toml``
(``tests/test_cli_outputs.py`` checks this table against it).  :func:`install_hint` words the
advice that error messages give for a missing module.  Imports nothing optional.
"""

from __future__ import annotations

from typing import Dict, Optional, Tuple

__all__ = ["DISTRIBUTION", "OPTIONAL_MODULES", "extra_for", "install_hint", "missing_module"]

#: The distribution (``pip install NAME``) that holds both packages.
DISTRIBUTION = "camgeo-dac"

#: ``{import name: (pip distribution, smallest extra that installs it)}``.
OPTIONAL_MODULES: Dict[str, Tuple[str, str]] = {
    "cv2": ("opencv-contrib-python-headless", "cv"),
    "scipy": ("scipy", "cv"),
    "yaml": ("pyyaml", "cv"),
    "plyfile": ("plyfile", "cv"),
    "tqdm": ("tqdm", "cv"),
    "PIL": ("pillow", "cv"),
    "torch": ("torch", "torch"),
    "torchvision": ("torchvision", "models"),
    "timm": ("timm", "models"),
    "huggingface_hub": ("huggingface_hub", "models"),
    "pluggy": ("pluggy", "models"),
    "safetensors": ("safetensors", "models"),
    "matplotlib": ("matplotlib", "models"),
    "tensorboard": ("tensorboard", "models"),
    "onnx": ("onnx", "deploy"),
    "onnxruntime": ("onnxruntime", "deploy"),
    "onnxscript": ("onnxscript", "deploy"),
    "openvino": ("openvino", "openvino"),
    "rosbags": ("rosbags", "robotics"),
    "rerun": ("rerun-sdk", "rerun"),
    "gradio": ("gradio", "web"),
    "hypothesis": ("hypothesis", "testing"),
    "pillow_heif": ("pillow-heif", "heif"),
}

#: extras of their own: ``dac`` needs ``models`` for everything else, these only for one feature
_OWN_EXTRAS = ("deploy", "openvino", "robotics", "rerun", "web", "testing", "heif")


def extra_for(module: str, prog: str = "") -> Optional[str]:
    """The extra that installs ``module`` (a dotted name counts by its top level), or ``None``.

    For the ``dac`` command it is ``models`` (which includes ``cv`` and ``torch``): ``dac`` needs it all
    (but the one-feature extras -- ``deploy``, ``openvino``, ``robotics``, ``rerun``, ``web``,
    ``testing``, ``heif`` -- stay their own).
    """
    entry = OPTIONAL_MODULES.get(module.split(".", 1)[0])
    if entry is None:
        return None
    return "models" if prog.split(" ", 1)[0] == "dac" and entry[1] not in _OWN_EXTRAS else entry[1]


def install_hint(module: str, prog: str = "") -> Optional[str]:
    """``pip install 'camgeo-dac[EXTRA]'`` for ``module``, or ``None`` when no extra holds it.

    Outside ``dac`` (which needs the whole extra) the package alone is offered too.
    """
    extra = extra_for(module, prog)
    if extra is None:
        return None
    hint = f"pip install '{DISTRIBUTION}[{extra}]'"
    if prog.split(" ", 1)[0] != "dac":
        hint += f" (or this package alone: pip install {OPTIONAL_MODULES[module.split('.', 1)[0]][0]})"
    return hint


def missing_module(exc: BaseException) -> Optional[str]:
    """The top-level name of the optional module that ``exc`` (or an exception it was raised from) did not find.

    Only :class:`ModuleNotFoundError` counts: a module that is installed but fails to import
    (``cannot import name ...``: another version) is not "missing".
    """
    seen = 0
    e: Optional[BaseException] = exc
    while e is not None and seen < 8:
        name = getattr(e, "name", None) if isinstance(e, ModuleNotFoundError) else None
        if name and name.split(".", 1)[0] in OPTIONAL_MODULES:
            return name.split(".", 1)[0]
        e = e.__cause__ or e.__context__
        seen += 1
    return None
