"""Backbones: the feature contract at non-square sizes, big families at tiny widths,
full-size construction (meta device), and weight loading without any network access."""

from __future__ import annotations

import socket

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("timm")

import dac_models  # noqa: E402
from dac_models.backbones import FeatureInfo, feature_size  # noqa: E402
from dac_models.backbones.timm_backbone import TimmBackbone, WeightsNotFoundError  # noqa: E402
from dac_models.registry import get_registry  # noqa: E402

SIZES = [(45, 63), (64, 90)]  # non-square, not multiples of 14/32


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tiny networks: one Torch thread


def _check_features(bb, x):
    feats = bb(x)
    info = bb.feature_info
    assert isinstance(info, FeatureInfo)
    assert len(feats) == len(info.channels) == len(info.strides)
    for f, c, s in zip(feats, info.channels, info.strides):
        assert f.shape == (x.shape[0], c, feature_size(x.shape[2], s), feature_size(x.shape[3], s))
        assert torch.isfinite(f).all()
    return feats


def assert_same_features(full, bb) -> None:
    """The backbone's feature maps are the timm model's last four intermediates."""
    x = torch.randn(1, 3, 64, 64)
    with torch.no_grad():
        ref = full.forward_intermediates(x, indices=4, intermediates_only=True)
        got = bb(x)
    for r, g in zip(ref[-4:], got):
        torch.testing.assert_close(g, r)


@pytest.mark.parametrize("name", [e.name for e in get_registry().entries("backbone")])
def test_registered_backbone_tiny_variant(name):
    torch.manual_seed(0)
    entry = get_registry().get("backbone", name)
    bb = dac_models.create_backbone(name, **entry.tiny_kwargs).eval()
    for hw in SIZES:
        with torch.no_grad():
            _check_features(bb, torch.randn(1, 3, *hw))


def test_timm_prefix_any_model():
    bb = dac_models.create_backbone("timm:test_convnext").eval()
    with torch.no_grad():
        _check_features(bb, torch.randn(2, 3, 50, 70))
    with pytest.raises(ValueError, match="unknown timm model"):
        dac_models.create_backbone("timm:resnet_does_not_exist")


def test_resnet101_full_500x700():
    bb = dac_models.create_backbone("resnet101").eval()
    assert bb.feature_info.channels == (256, 512, 1024, 2048)
    assert bb.feature_info.strides == (4, 8, 16, 32)
    with torch.no_grad():
        feats = _check_features(bb, torch.randn(1, 3, 500, 700))
    assert [tuple(f.shape[-2:]) for f in feats] == [(125, 175), (63, 88), (32, 44), (16, 22)]
    # the official key layout (conv1, layer1..4) survives, so official weights map by prefix
    keys = set(bb.state_dict())
    assert {"model.conv1.weight", "model.layer1.0.conv1.weight", "model.layer4.2.bn3.running_var"} <= keys


def test_swin_large_constructs_on_meta():
    with torch.device("meta"):
        bb = dac_models.create_backbone("swin_large_patch4_window7_224", img_size=(512, 704))
    assert bb.feature_info.channels == (192, 384, 768, 1536)  # official Swin-L-22k dims
    assert bb.feature_info.strides == (4, 8, 16, 32)
    assert bb.pad_multiple == 32
    n = sum(p.numel() for p in bb.parameters())
    assert 190e6 < n < 200e6


def test_swin_and_dinov2_smallest_real_widths_nonsquare():
    torch.manual_seed(0)
    swin = dac_models.create_backbone("swin_tiny_patch4_window7_224", img_size=(96, 160)).eval()
    with torch.no_grad():
        feats = _check_features(swin, torch.randn(1, 3, 100, 150))  # padded to 128x160 inside
    assert swin.feature_info.channels == (96, 192, 384, 768)
    assert tuple(feats[0].shape[-2:]) == (25, 38)
    vit = dac_models.create_backbone("vit_small_patch14_dinov2").eval()
    assert vit.feature_info.channels == (384,) * 4 and vit.feature_info.strides == (14,) * 4
    with torch.no_grad():
        feats = _check_features(vit, torch.randn(1, 3, 50, 70))
    assert tuple(feats[0].shape[-2:]) == (4, 5)


def test_padding_does_not_change_unpadded_swin_result():
    """A Swin built for one size gives the same features at another (dynamic windows + padding)."""
    torch.manual_seed(0)
    kw = dict(embed_dim=16, depths=(1, 1, 1, 1), num_heads=(1, 1, 1, 1))
    a = TimmBackbone("swin_tiny_patch4_window7_224", img_size=(224, 224), **kw).eval()
    b = TimmBackbone("swin_tiny_patch4_window7_224", img_size=(256, 320), **kw).eval()
    b.load_state_dict(a.state_dict())
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        for fa, fb in zip(a(x), b(x)):
            torch.testing.assert_close(fa, fb, rtol=1e-5, atol=1e-5)


@pytest.fixture
def no_network(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)


def test_pretrained_missing_path_is_clear(no_network, tmp_path):
    missing = tmp_path / "nope.safetensors"
    with pytest.raises(WeightsNotFoundError, match="nope.safetensors"):
        dac_models.create_backbone("resnet101", pretrained=str(missing))


def test_pretrained_true_offline_empty_cache(no_network, tmp_path, monkeypatch):
    import huggingface_hub.constants as hfc

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(hfc, "HF_HUB_CACHE", str(tmp_path / "hf"))
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    with pytest.raises(WeightsNotFoundError) as ei:
        dac_models.create_backbone("resnet101", pretrained=True)
    msg = str(ei.value)
    assert "never downloads" in msg and "timm/resnet101" in msg and "pretrained='/path/to/" in msg
    assert isinstance(ei.value, FileNotFoundError)


def test_pretrained_from_local_safetensors(no_network, tmp_path):
    import timm
    from safetensors.torch import save_file

    torch.manual_seed(1)
    full = timm.create_model("test_resnet", pretrained=False).eval()
    path = tmp_path / "w.safetensors"
    save_file({k: v.contiguous() for k, v in full.state_dict().items()}, str(path))
    bb = dac_models.create_backbone("resnet101", model_name="test_resnet", pretrained=str(path)).eval()
    assert_same_features(full, bb)


def test_pretrained_refuses_arbitrary_pickle(no_network, tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pickle code executed",))

    path = tmp_path / "w.pth"
    torch.save({"state_dict": Evil()}, str(path))
    with pytest.raises(Exception, match="(?i)weights_only|unpickl|global"):
        dac_models.create_backbone("resnet101", model_name="test_resnet", pretrained=str(path))


def test_bad_inputs():
    bb = dac_models.create_backbone("tiny_cnn")
    with pytest.raises(ValueError, match="x must be"):
        bb(torch.randn(3, 32, 32))
    with pytest.raises(ValueError, match="no pretrained"):
        dac_models.create_backbone("tiny_cnn", pretrained=True)
    with pytest.raises(ValueError, match="equal length"):
        FeatureInfo((1, 2), (4,))


def test_pretrained_true_uses_local_hf_cache(no_network, tmp_path, monkeypatch):
    """pretrained=True finds the file in a (fake, local) Hugging Face cache and never downloads."""
    import huggingface_hub.constants as hfc
    import timm
    from safetensors.torch import save_file

    cache = tmp_path / "hub"
    repo = cache / "models--timm--test_resnet.r160_in1k"
    commit = "0" * 40
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(commit)
    snap = repo / "snapshots" / commit
    snap.mkdir(parents=True)
    torch.manual_seed(3)
    full = timm.create_model("test_resnet", pretrained=False).eval()
    save_file({k: v.contiguous() for k, v in full.state_dict().items()}, str(snap / "model.safetensors"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(hfc, "HF_HUB_CACHE", str(cache))
    bb = dac_models.create_backbone("timm:test_resnet", pretrained=True).eval()
    assert_same_features(full, bb)


@pytest.mark.parametrize("url, name", [
    ("https://example.invalid/weights/r50-abc123.pth?download=1", "r50-abc123.pth"),
    # timm's pair form: (url, the file's name in the torch-hub cache); its name used to crash the lookup
    (("https://example.invalid/weights/download", "r50-cached.pth"), "r50-cached.pth"),
])
def test_pretrained_true_finds_torch_hub_checkpoint(no_network, tmp_path, monkeypatch, url, name):
    """pretrained=True looks in $TORCH_HOME/hub/checkpoints under the name timm would download to."""
    import timm.models
    from timm.models._pretrained import PretrainedCfg

    from dac_models.backbones.timm_backbone import resolve_pretrained_file

    monkeypatch.setattr(timm.models, "get_pretrained_cfg", lambda model_name: PretrainedCfg(url=url))
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    target = tmp_path / "torch" / "hub" / "checkpoints" / name
    with pytest.raises(WeightsNotFoundError, match=name):
        resolve_pretrained_file("some_model", True)
    target.parent.mkdir(parents=True)
    target.write_bytes(b"weights")
    assert resolve_pretrained_file("some_model", True) == str(target)


def test_feature_info_reader_and_its_deprecated_name():
    """backbones.check_backbone was renamed backbone_feature_info (the plugin contract checks are
    dac_models.testing.check_backbone); the old name still works, with a DeprecationWarning."""
    from dac_models.backbones import FeatureInfo, TinyCNN, backbone_feature_info, check_backbone

    net = TinyCNN()
    info = backbone_feature_info(net)
    assert isinstance(info, FeatureInfo) and info == net.feature_info
    with pytest.warns(DeprecationWarning, match="backbone_feature_info"):
        assert check_backbone(net) == info
    with pytest.raises(TypeError, match="no feature_info"):
        backbone_feature_info(torch.nn.Linear(2, 2))
