"""dac_models.testing: every built-in backbone and head keeps the contract, and modules broken on
purpose are caught with a message naming the module, the property and the broken promise."""

from __future__ import annotations

import re
import sys

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("timm")

import torch.nn.functional as F  # noqa: E402
from conftest import requires_cuda  # noqa: E402
from torch import nn  # noqa: E402

from dac_models.backbones import Backbone, FeatureInfo, TinyCNN  # noqa: E402
from dac_models.registry import UnknownNameError, get_registry  # noqa: E402
from dac_models.testing import BACKBONE_PROPERTIES, HEAD_PROPERTIES, check_backbone, check_head  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tiny networks: one Torch thread

SLOW_VIT_EXPORT = ("TorchScript lacks aten::_upsample_bicubic2d_aa (the DINOv2 position-embedding resize), so the "
                   "export falls back to dynamo: ~13 s on 2 cores, too slow for this file")
SLOW_SWIN_EXPORT = "a TorchScript export of a Swin takes ~5 s here; swin_large_22k's export is checked"

#: registered built-in backbone -> (check_backbone arguments); each is built with its tiny_kwargs
BACKBONE_CASES = {
    "tiny_cnn": {},
    "resnet50": {},
    "efficientnet_b5": {},
    "convnext_tiny": {},
    "swin_large_22k": {},
    "swin_tiny_patch4_window7_224": {"skip": {"onnx": SLOW_SWIN_EXPORT}},
    "vit_small_patch14_dinov2": {"skip": {"onnx": SLOW_VIT_EXPORT}},
}
#: registered built-ins whose tiny variant is the very network of a case above
SAME_TINY_NETWORK = {
    "resnet101": "resnet50",  # both tiny variants are timm's test_resnet
    "swin_base_patch4_window7_224": "swin_tiny_patch4_window7_224",  # the same TINY_SWIN widths
    "swin_large_patch4_window7_224": "swin_tiny_patch4_window7_224",
    "vit_base_patch14_dinov2": "vit_small_patch14_dinov2",  # the same TINY_VIT widths
}


def _builtin(kind: str) -> list:
    return [e.name for e in get_registry().entries(kind) if e.plugin == "dac_models._builtin"]


def test_every_builtin_backbone_has_a_case():
    missing = sorted(set(_builtin("backbone")) - set(BACKBONE_CASES) - set(SAME_TINY_NETWORK))
    assert not missing, f"built-in backbones without a case in BACKBONE_CASES: {missing}"
    for name, twin in SAME_TINY_NETWORK.items():
        reg = get_registry()
        assert reg.get("backbone", name).tiny_kwargs == reg.get("backbone", twin).tiny_kwargs


@pytest.mark.parametrize("name", sorted(BACKBONE_CASES))
def test_builtin_backbone_keeps_the_contract(name):
    report = check_backbone(name, tiny=True, **BACKBONE_CASES[name])
    assert report.name == name and report.kind == "backbone"
    ran = set(report.passed) | set(report.skipped)
    assert ran == set(BACKBONE_PROPERTIES)
    assert set(report.skipped) == set(BACKBONE_CASES[name].get("skip", {}))


def test_full_size_resnet18_not_pretrained():
    """A real-size network (timm's resnet18 layout, built natively, random weights)."""
    report = check_backbone("timm:resnet18", sizes=((64, 96), (97, 131)),
                            skip={"bf16": "bf16 convolutions of 11M parameters take ~5 s on this CPU",
                                  "onnx": "tiny_cnn and resnet50 cover the convolution export"})
    assert report.passed == ("factory", "feature_info", "determinism", "batch_independence", "state_dict", "gradients")


#: registered built-in head -> check_head arguments (built with its tiny_kwargs for tiny_cnn's feature maps)
HEAD_CASES = {
    "idisc_erp": {},
    "idisc": {"skip": {"onnx": "the FPN / AFP / ISD graph of idisc_erp, whose export is checked, with a planar "
                                "PE that traces to a constant; ~5 s"}},
}


def test_every_builtin_head_has_a_case():
    assert set(_builtin("head")) == set(HEAD_CASES)


@pytest.mark.parametrize("name", sorted(HEAD_CASES))
def test_builtin_heads_keep_the_contract(name):
    report = check_head(name, tiny=True, **HEAD_CASES[name])
    assert set(report.passed) | set(report.skipped) == set(HEAD_PROPERTIES)
    assert set(report.skipped) == set(HEAD_CASES[name].get("skip", {}))


def test_head_with_the_deformable_attention_decoder():
    """The official attn_dec: true variant (dac_swinl.outdoor), at tiny widths."""
    report = check_head("idisc", tiny=True, kwargs={"pixel_decoder": "defattn", "decoder_depth": 1, "decoder_heads": 2,
                                                    "decoder_points": 2},
                        skip={"onnx": "its export holds (checked by hand: 4 s on 2 cores), too slow for this file"})
    assert len(report.passed) == len(HEAD_PROPERTIES) - 1


def test_head_instance_with_the_features_of_a_two_level_backbone():
    from dac_models._builtin import TINY_HEAD
    from dac_models.heads import IDiscHead

    head = IDiscHead((8, 16), (8, 16), erp=True, **TINY_HEAD)
    report = check_head(head, (8, 16), (8, 16), only=["output", "inputs", "gradients"])
    assert report.name == "IDiscHead" and report.passed == ("output", "inputs", "gradients")


@requires_cuda
@pytest.mark.cuda
def test_checks_on_a_cuda_device():
    """On a GPU: bf16 autocast on CUDA, determinism within 1e-5, ONNX still on the CPU."""
    report = check_backbone("tiny_cnn", device="cuda")
    assert report.passed == BACKBONE_PROPERTIES
    report = check_head("idisc_erp", tiny=True, device="cuda")
    assert report.passed == HEAD_PROPERTIES


# -- broken on purpose ------------------------------------------------------------------------
class ChannelLie(TinyCNN):
    """feature_info claims 128 channels for stage 2; the stage makes 24."""

    def __init__(self):
        super().__init__()
        self.feature_info = FeatureInfo((16, 128, 32, 48), (4, 8, 16, 32))


class StrideLie(TinyCNN):
    """feature_info claims stride 16 for the last stage; it is 32."""

    def __init__(self):
        super().__init__()
        self.feature_info = FeatureInfo((16, 24, 32, 48), (4, 8, 16, 16))


class FloorSizes(nn.Module):
    """Unpadded stride-2 convolutions: floor(H / 4) maps where the model assumes ceil."""

    def __init__(self):
        super().__init__()
        self.a = nn.Conv2d(3, 8, 2, stride=2)
        self.b = nn.Conv2d(8, 8, 2, stride=2)
        self.feature_info = FeatureInfo((8,), (4,))

    def forward(self, x):
        return [self.b(torch.relu(self.a(x)))]


class DropoutInEval(TinyCNN):
    """Dropout called with training=True: random in eval mode too."""

    def forward_features(self, x):
        return [F.dropout(f, 0.2, training=True) for f in super().forward_features(x)]


class UnusedParameter(TinyCNN):
    def __init__(self):
        super().__init__()
        self.refine = nn.Conv2d(48, 48, 1)  # never called


class BatchCoupled(TinyCNN):
    """Subtracts the batch mean in eval mode too."""

    def forward_features(self, x):
        return [f - f.mean(0, keepdim=True) for f in super().forward_features(x)]


class ItemScale(TinyCNN):
    """Reads a scale through .item(): a trace bakes the first input's value into the graph."""

    def forward_features(self, x):
        scale = float(x.abs().mean().item())
        return [f * scale for f in super().forward_features(x)]


class PlainTensorState(Backbone):
    """A gain held as a plain tensor attribute: not in state_dict(), differs between instances."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 8, 3, stride=4, padding=1)
        self.gain = torch.rand(1) + 0.5
        self.feature_info = FeatureInfo((8,), (4,))

    def forward_features(self, x):
        return [self.conv(x) * self.gain]


class CountsCalls(TinyCNN):
    """Counts forwards in a buffer, in eval mode too."""

    def __init__(self):
        super().__init__()
        self.register_buffer("calls", torch.zeros((), dtype=torch.int64))

    def forward_features(self, x):
        self.calls += 1
        return super().forward_features(x)


class PickledExtraState(TinyCNN):
    """Extra state that is not a tensor: torch.load(weights_only=True) refuses it."""

    def get_extra_state(self):
        return {"config": FeatureInfo((1,), (1,))}

    def set_extra_state(self, state):
        pass


def _fails(call, *patterns):
    with pytest.raises(AssertionError) as info:
        call()
    msg = str(info.value)
    for p in patterns:
        assert re.search(p, msg), f"{p!r} not in {msg!r}"
    return msg


def test_channels_feature_info_does_not_produce():
    _fails(lambda: check_backbone(ChannelLie()),
           r"^backbone 'ChannelLie' \[feature_info\]: feature_info says stage 2 has 128 channels at stride 8, "
           r"forward gave 24 channels at stride 8 for a 64x96 input$")


def test_wrong_stride():
    _fails(lambda: check_backbone(StrideLie(), only="feature_info", name="stride_lie"),
           r"^backbone 'stride_lie' \[feature_info\]: feature_info says stage 4 has 48 channels at stride 16, "
           r"forward gave 48 channels at stride 32 \(a 2x3 map; stride 16 gives 4x6\) for a 64x96 input$")


def test_floor_instead_of_ceil():
    _fails(lambda: check_backbone(FloorSizes(), only=["feature_info"]),
           r"\[feature_info\]: feature_info says stage 1 has 8 channels at stride 4, forward gave 8 channels in "
           r"a 12x17 map, floor\(H/4\) x floor\(W/4\); the DAC model assumes ceil\(H/stride\) x ceil\(W/stride\) "
           r"= 13x18 .* for a 50x70 input$")


def test_nondeterministic_in_eval_mode():
    _fails(lambda: check_backbone(DropoutInEval(), only=["determinism"]),
           r"^backbone 'DropoutInEval' \[determinism\]: two eval-mode forwards of the same input give different "
           r"stage 1 \(stride 4\) .*dropout called with training=True")
    # the full check lists every promise the dropout breaks, determinism among them
    msg = _fails(lambda: check_backbone(DropoutInEval(), skip={"onnx": "not needed here"}),
                 r"^backbone 'DropoutInEval' breaks \d of 6 properties \(held: feature_info[,)]")
    assert "factory" not in msg  # an instance: skipped, not held or broken
    assert "  [determinism] two eval-mode forwards" in msg
    assert re.search(r"  \[batch_independence\] .*\(likely a consequence of \[determinism\]", msg)


def test_parameter_without_gradient():
    _fails(lambda: check_backbone(UnusedParameter(), only=["gradients"]),
           r"^backbone 'UnusedParameter' \[gradients\]: 2 of \d+ trainable parameters get no gradient .*"
           r"'refine.weight \(48, 48, 1, 1\)', 'refine.bias \(48,\)'")


def test_batch_coupling_in_eval_mode():
    _fails(lambda: check_backbone(BatchCoupled(), only=["batch_independence", "determinism"]),
           r"^backbone 'BatchCoupled' \[batch_independence\]: stage 1 \(stride 4\) of sample 0 computed alone "
           r"differs from the same sample in a batch of 2")


def test_eval_forward_that_changes_the_state_dict():
    _fails(lambda: check_backbone(CountsCalls(), only=["determinism"]),
           r"^backbone 'CountsCalls' \[determinism\]: an eval-mode forward changed 'calls' in the state dict")


def test_state_dict_that_weights_only_loading_refuses():
    _fails(lambda: check_backbone(PickledExtraState(), only=["state_dict"]),
           r"^backbone 'PickledExtraState' \[state_dict\]: state_dict\(\) does not survive torch.save \+ "
           r"torch.load\(weights_only=True\)")


def test_onnx_graph_with_a_baked_in_value():
    _fails(lambda: check_backbone(ItemScale(), only=["onnx"]),
           r"^backbone 'ItemScale' \[onnx\]: onnxruntime's stage 1 \(stride 4\) differs from torch's .* second "
           r"97x131 input after export \(torchscript\): the trace baked something in")


def test_factory_without_pretrained():
    def no_pretrained(width=8):
        return TinyCNN((width, width, width, width))

    _fails(lambda: check_backbone(no_pretrained, only=["factory"]),
           r"^backbone 'no_pretrained' \[factory\]: factory\(pretrained=False, ...\) raised TypeError: .*a backbone "
           r"factory takes pretrained=")
    report = check_backbone(TinyCNN(), only=["factory", "feature_info"])
    assert report.passed == ("feature_info",) and "given an instance" in report.skipped["factory"]


def test_state_outside_the_state_dict_is_caught_through_a_factory():
    _fails(lambda: check_backbone(PlainTensorState, name="plain_state", only=["state_dict"]),
           r"^backbone 'plain_state' \[state_dict\]: a fresh instance from the factory, loaded with the saved "
           r"state dict, gives a different stage 1 \(stride 4\)")


# -- heads broken on purpose --------------------------------------------------------------
class ProbeHead(nn.Module):
    """A per-pixel head on the finest map; ``mode`` breaks one promise."""

    uses_lonlat = False

    def __init__(self, in_channels, in_strides, mode="ok"):
        super().__init__()
        self.mode = mode
        self.proj = nn.ModuleList(nn.Conv2d(c, 4, 1) for c in in_channels)
        self.out = nn.Conv2d(4, 1 if mode != "two_channels" else 2, 1)

    def forward(self, features, *, lonlat=None, mask=None):
        size = features[0].shape[-2:]
        used = features[:-1] if self.mode == "ignores_coarsest" else features
        if self.mode == "mask_unresized" and mask is not None:
            features = [features[0] * mask] + list(features[1:])  # the input-size mask on a stride-4 map
        x = sum(F.interpolate(p(f), size=size, mode="bilinear", align_corners=True) for p, f in zip(self.proj, used))
        if self.mode == "bf16_accumulator":
            acc = torch.zeros(x.shape, dtype=torch.float32, device=x.device)
            x = acc.index_add_(1, torch.arange(x.shape[1], device=x.device), x)
        y = self.out(torch.relu(x))
        if self.mode == "fixed_size":
            y = F.interpolate(y, size=(32, 32), mode="bilinear", align_corners=True)
        depth = torch.exp(y.clamp(-20, 20))
        return {"depth": -depth if self.mode == "sign_slip" else depth}


CH, ST = (16, 24, 32, 48), (4, 8, 16, 32)


def test_probe_head_keeps_the_contract():
    report = check_head(ProbeHead, kwargs={"mode": "ok"}, skip={"onnx": "the built-in heads cover the export"})
    assert report.name == "ProbeHead" and len(report.passed) == len(HEAD_PROPERTIES) - 1


def test_head_returning_the_wrong_size():
    _fails(lambda: check_head(ProbeHead(CH, ST, "fixed_size"), CH, ST, name="fixed", only=["output"]),
           r"^head 'fixed' \[output\]: depth is \(2, 1, 32, 32\) for a 64x96 input: no output stride s gives "
           r"ceil\(H/s\) x ceil\(W/s\) = 32x32")
    _fails(lambda: check_head(ProbeHead(CH, ST, "two_channels"), CH, ST, only=["output"]),
           r"\[output\]: out\['depth'\] is \(2, 2, 16, 24\) for a 64x96 input; the DAC model expects \(B, 1, h, w\)")


def test_head_that_breaks_with_a_mask():
    _fails(lambda: check_head(ProbeHead(CH, ST, "mask_unresized"), CH, ST, only=["output", "inputs"]),
           r"^head 'ProbeHead' \[inputs\]: forward with a disc-shaped bool mask raised RuntimeError: .* \(for a "
           r"64x96 input\)$")


def test_head_with_non_positive_depth():
    _fails(lambda: check_head(ProbeHead(CH, ST, "sign_slip"), CH, ST, only=["output"]),
           r"\[output\]: depth has values <= 0 .* for a 64x96 input: depth is range in metres, positive")


def test_head_ignoring_a_feature_map():
    _fails(lambda: check_head(ProbeHead(CH, ST, "ignores_coarsest"), CH, ST, only=["gradients"]),
           r"\[gradients\]: 2 of 10 trainable parameters get no gradient .*'proj.3.weight \(4, 48, 1, 1\)', "
           r"'proj.3.bias \(4,\)'")
    head = ProbeHead(CH, ST, "ignores_coarsest")
    head.proj[3].requires_grad_(False)  # frozen: then the map itself is what nothing reaches
    _fails(lambda: check_head(head, CH, ST, only=["gradients"]),
           r"\[gradients\]: no gradient reaches feature map 4 \(stride 32, 48 channels\): the head ignores it")


def test_head_failing_under_bf16_autocast():
    _fails(lambda: check_head(ProbeHead(CH, ST, "bf16_accumulator"), CH, ST, only=["bf16", "output"]),
           r"^head 'ProbeHead' \[bf16\]: forward under torch.autocast\('cpu', dtype=torch.bfloat16\) raised "
           r"RuntimeError: index_add_\(\).*for a 97x131 input")


# -- the checks themselves ------------------------------------------------------------------
def test_checks_leave_the_module_and_the_random_state_alone():
    bb = TinyCNN().train()
    before = {k: v.clone() for k, v in bb.state_dict().items()}
    rng = torch.get_rng_state()
    check_backbone(bb, skip={"onnx": "not needed here"})
    assert bb.training and all(torch.equal(v, bb.state_dict()[k]) for k, v in before.items())
    assert torch.equal(rng, torch.get_rng_state())


def test_skip_needs_a_known_property_and_a_reason():
    report = check_backbone("tiny_cnn", only=["feature_info", "onnx"], skip={"onnx": "exported elsewhere"})
    assert report.passed == ("feature_info",) and report.skipped == {"onnx": "exported elsewhere"}
    assert "onnx: skipped (exported elsewhere)" in str(report)
    with pytest.raises(ValueError, match=r"skip: unknown backbone properties \['onxx'\]; the properties are"):
        check_backbone("tiny_cnn", skip={"onxx": "typo"})
    with pytest.raises(ValueError, match=r"skip\['onnx'\] must state a reason"):
        check_backbone("tiny_cnn", skip={"onnx": " "})
    with pytest.raises(ValueError, match=r"only: unknown head properties \['depth'\]"):
        check_head("idisc", only=["depth"])


def test_onnx_is_skipped_with_the_reason_without_onnxruntime(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime -> ImportError
    report = check_backbone("tiny_cnn", only=["onnx"])
    assert report.passed == () and "onnxruntime is not installed" in report.skipped["onnx"]


def test_bad_arguments_name_the_parameter():
    with pytest.raises(UnknownNameError, match="tiny_cn"):
        check_backbone("tiny_cn")
    with pytest.raises(TypeError, match="kwargs= and tiny= build a backbone from a registry name or a factory"):
        check_backbone(TinyCNN(), kwargs={"widths": (8, 8, 8, 8)})
    with pytest.raises(TypeError, match="needs in_channels and in_strides for a head instance"):
        check_head(ProbeHead(CH, ST))
    with pytest.raises(ValueError, match="batch must be an integer >= 2"):
        check_backbone("tiny_cnn", batch=1)
    with pytest.raises(ValueError, match="sizes must be"):
        check_backbone("tiny_cnn", sizes=[(64,)])
    with pytest.raises(ValueError, match="in_strides"):
        check_head("idisc", (16, 24), (8, 4))
    with pytest.raises(TypeError, match="must be an nn.Module, a registered backbone name or a factory"):
        check_backbone(42)
