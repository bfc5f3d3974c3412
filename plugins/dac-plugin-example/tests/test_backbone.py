"""The example plugin's backbone and head meet the dac_models contract: each test is one call."""

import importlib.metadata as md

import pytest

pytest.importorskip("torch")

from dac_plugin_example import linear_head, mini_cnn  # noqa: E402

from dac_models.testing import check_backbone, check_head  # noqa: E402


def test_mini_cnn_meets_the_backbone_contract() -> None:
    check_backbone(mini_cnn, name="example_mini_cnn")


def test_linear_head_meets_the_head_contract() -> None:
    # the feature maps of mini_cnn at its default width: 8 channels at stride 8, 16 at stride 16
    check_head(linear_head, in_channels=(8, 16), in_strides=(8, 16), name="example_linear")


def _installed() -> bool:
    try:
        md.distribution("dac-plugin-example")
    except md.PackageNotFoundError:
        return False
    return True


@pytest.mark.skipif(not _installed(), reason="dac-plugin-example is not installed (pip install -e plugins/dac-plugin-example)")
def test_registered_names_build_what_passes() -> None:
    """Installed, the entry point's names build the same modules through the registry."""
    check_backbone("example_mini_cnn", kwargs={"width": 4}, only=["feature_info", "gradients"])
    check_head("example_linear", (4, 8), (8, 16), kwargs={"hidden": 4}, only=["output", "gradients"])
