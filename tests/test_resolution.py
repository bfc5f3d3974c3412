"""The paper's test-resolution rule: the published test sizes, the forward ratio, the CLI option."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

import camgeo
from dac_models.resolution import (
    PAPER_TEST_SIZES,
    PAPER_TRAIN_HW,
    paper_forward_ratio,
    paper_test_size,
    parse_resolution,
)

EXAMPLES = Path(camgeo.__file__).resolve().parent / "examples"


# The native sizes of the test images (H, W): Pano3D renders 512 x 1024, ScanNet++ DSLR
# resized_images 1168 x 1752, KITTI-360 fisheye 1400 x 1400, NYUv2 480 x 640.
@pytest.mark.parametrize("name,image_hw", [
    ("matterport3d", (512, 1024)),
    ("gv2", (512, 1024)),
    ("scannetpp", (1168, 1752)),
    ("kitti360", (1400, 1400)),
    ("nyu", (480, 640)),
])
def test_rule_gives_each_published_test_size(name, image_hw):
    assert PAPER_TRAIN_HW == (500, 700)
    assert paper_test_size(image_hw) == PAPER_TEST_SIZES[name]


def test_published_sizes_are_the_released_configs():
    # fwd_sz of configs/test/dac_{resnet101,swinl}_{indoor,outdoor}_test_<set>.json
    assert PAPER_TEST_SIZES == {"matterport3d": (512, 1024), "gv2": (512, 1024), "scannetpp": (500, 750),
                                "kitti360": (700, 700), "nyu": (480, 640), "kitti": (300, 1000)}


def test_rule_branches_and_the_readings_it_excludes():
    # below twice the training size in both dimensions: kept, even if larger than the patch
    assert paper_test_size((999, 1399)) == (999, 1399)
    # one dimension at twice the training size: brought to the training size, aspect kept
    assert paper_test_size((1000, 1000)) == (700, 700)
    assert paper_test_size((2000, 1000)) == (1400, 700)  # covers 500 x 700: the width decides
    # "fit inside" (min) would give 467 x 700 for ScanNet++ and 500 x 500 for KITTI-360
    H, W = 1168, 1752
    s_min = min(500 / H, 700 / W)
    assert (round(H * s_min), round(W * s_min)) == (467, 700)
    assert paper_test_size((H, W), train_hw=(100, 140)) == (100, 150)
    for bad in ((0, 10), (10,), "ab", (10, -1)):
        with pytest.raises(ValueError):
            paper_test_size(bad)


def test_forward_ratio_fits_the_canonical_patch_into_the_test_size():
    # a 512 x 1024 panorama against the canonical 1400 x 2800 ERP: 512 / 1400
    assert paper_forward_ratio((1400, 2800), (512, 1024)) == pytest.approx(512 / 1400)
    # the authors' ScanNet++ patch 933 x 1400 for a 1168 x 1752 image: letterbox into 500 x 750
    assert paper_forward_ratio((933, 1400), (1168, 1752)) == pytest.approx(min(500 / 933, 750 / 1400))
    # KITTI-360: 1400 x 1400 patch -> 700 x 700
    assert paper_forward_ratio((1400, 1400), (1400, 1400)) == 0.5
    # never above the canonical resolution (NYU's 474 x 632 patch stays at 1)
    assert paper_forward_ratio((474, 632), (480, 640)) == 1.0


def test_infer_forward_ratio_paper_rule():
    from dac_models.infer import forward_ratio

    assert forward_ratio((1400, 1400), (500, 700), "paper", image_hw=(1400, 1400)) == 0.5
    assert forward_ratio((1400, 2800), (500, 700), "paper", image_hw=(512, 1024)) == pytest.approx(512 / 1400)
    # the train rule, for comparison, brings KITTI-360 to 500 x 500
    assert forward_ratio((1400, 1400), (500, 700), "train") == pytest.approx(500 / 1400)


def _paper_predictor():
    torch = pytest.importorskip("torch")
    import dac_models
    from dac_models.infer import DepthAnyCamera

    torch.manual_seed(0)
    net = dac_models.create_model("dac_tiny").eval()
    cfg = dataclasses.replace(net.config, erp_height=1400, patch_size=(500, 700))
    return DepthAnyCamera(net, config=cfg, device="cpu", resolution="paper")


def test_depth_any_camera_paper_rule_on_the_test_cameras():
    dac = _paper_predictor()
    # Pano3D: the network sees the panorama at its own 512 x 1024
    plan = dac.plan(camgeo.Equirectangular.full(512))
    assert (plan.patch.height, plan.patch.width) == (512, 1024) and plan.forward_height == 512
    assert plan.scale == pytest.approx(512 / 1400)
    # KITTI-360 fisheye 1400 x 1400: our covering patch fits the 700 x 700 test size
    mei = camgeo.load_camera(EXAMPLES / "kitti360_mei.json")
    assert mei.size == (1400, 1400)
    plan = dac.plan(mei)
    h, w = plan.patch.height, plan.patch.width
    assert h <= 701 and w <= 701 and max(h, w) >= 699
    # a ScanNet++-sized Kannala-Brandt fisheye 1168 x 1752 fits 500 x 750
    kb = camgeo.KannalaBrandt(width=1752, height=1168, fx=790.0, fy=790.0, cx=875.5, cy=583.5,
                              k1=-0.03, k2=-0.005, k3=-0.002, k4=0.0001)
    plan = dac.plan(kb)
    h, w = plan.patch.height, plan.patch.width
    assert h <= 501 and w <= 751 and (h >= 499 or w >= 749)
    assert plan.scale == pytest.approx(plan.forward_height / 1400)


def test_parse_resolution_and_predict_option():
    assert parse_resolution("paper") == "paper" and parse_resolution("0.5") == 0.5
    for bad in ("1.5", "0", "nan", "big"):
        with pytest.raises(ValueError):
            parse_resolution(bad)
    from dac_models.cli import build_parser

    args = build_parser().parse_args(["predict", "x.png", "--camera", "c.json", "-o", "o", "--resolution", "paper"])
    assert args.resolution == "paper"
    assert build_parser().parse_args(["predict", "x.png", "--camera", "c.json", "-o", "o"]).resolution == "train"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["predict", "x.png", "--camera", "c.json", "-o", "o", "--resolution", "2"])
    assert math.isclose(build_parser().parse_args(
        ["predict", "x.png", "--camera", "c.json", "-o", "o", "--resolution", "0.25"]).resolution, 0.25)
