"""BandNet: our compact window-band segmentation network (torch; for training and export only).

A depthwise-separable encoder-decoder (strides 2-16, dilated context at the
bottom, skip connections) that predicts, at half the input resolution, two
maps: the window band (every carriage's band, windows and the gaps between
them) and the outline (what separates the bands of neighbouring cars where
they nearly touch). Instances are the connected parts of band minus
outline (``estimator.learned``). About 30 k parameters at width 16: 7 ms for a
360 x 640 input in onnxruntime on 2 cores.

Inference does not need torch: the trained model is exported to ONNX
(``export_onnx``) and run by onnxruntime.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["BandNet", "export_onnx", "freeze_norm_statistics", "load_onnx_weights"]


def _dw(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    """Depthwise 3x3 then pointwise 1x1, each with batch norm and ReLU."""
    return nn.Sequential(
        nn.Conv2d(cin, cin, 3, stride, dilation, dilation=dilation, groups=cin, bias=False),
        nn.BatchNorm2d(cin), nn.ReLU(inplace=True),
        nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class BandNet(nn.Module):
    """Input (N, 3, H, W) RGB in 0-1; output (N, 2, ceil(H/2), ceil(W/2)) logits: band, outline."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        w = width
        self.width = width
        self.stem = nn.Sequential(nn.Conv2d(3, w, 3, 2, 1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True))
        self.e2 = nn.Sequential(_dw(w, 2 * w, 2), _dw(2 * w, 2 * w))
        self.e3 = nn.Sequential(_dw(2 * w, 3 * w, 2), _dw(3 * w, 3 * w, dilation=2))
        self.e4 = nn.Sequential(_dw(3 * w, 4 * w, 2), _dw(4 * w, 4 * w, dilation=2), _dw(4 * w, 4 * w, dilation=4))
        self.d3 = _dw(7 * w, 2 * w)
        self.d2 = _dw(4 * w, 2 * w)
        self.d1 = _dw(3 * w, w)
        self.head = nn.Conv2d(w, 2, 1)

    @staticmethod
    def _up_to(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        up = nn.functional.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        return up[..., : ref.shape[2], : ref.shape[3]]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1 = self.stem(x)
        x2 = self.e2(x1)
        x3 = self.e3(x2)
        x4 = self.e4(x3)
        y = self.d3(torch.cat([self._up_to(x4, x3), x3], 1))
        y = self.d2(torch.cat([self._up_to(y, x2), x2], 1))
        y = self.d1(torch.cat([self._up_to(y, x1), x1], 1))
        return self.head(y)


def load_onnx_weights(model: BandNet, path) -> None:
    """Start ``model`` from an exported model's weights (a shipped ``model.onnx``: fine-tuning it).

    The export folds each batch norm into the convolution before it; here each convolution takes the
    folded weights and its batch norm the folded bias with unit scale and the identity's statistics,
    so the network computes what the ONNX model computes, and training goes on from there (with the
    batch norms' statistics held: ``freeze_norm_statistics``). The convolutions are matched in order
    and by shape (a model of another width is refused).
    """
    import onnx
    from onnx import numpy_helper

    inits = onnx.load(str(path)).graph.initializer
    named = {i.name: numpy_helper.to_array(i) for i in inits}
    folded = [numpy_helper.to_array(i) for i in inits if not i.name.startswith("head.")]
    convs = [m for name, m in model.named_modules() if isinstance(m, nn.Conv2d) and not name.startswith("head")]
    bns = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    if len(folded) != 2 * len(convs) or len(bns) != len(convs):
        raise ValueError(f"{path}: {len(folded) // 2} folded convolutions, the network has {len(convs)}")
    with torch.no_grad():
        for k, (conv, bn) in enumerate(zip(convs, bns)):
            w, b = folded[2 * k], folded[2 * k + 1]
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise ValueError(f"{path}: convolution {k} is {tuple(w.shape)}, the network's {tuple(conv.weight.shape)}")
            conv.weight.copy_(torch.from_numpy(np.array(w)))
            bn.weight.fill_(1.0)
            bn.bias.copy_(torch.from_numpy(np.array(b)))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)
        model.head.weight.copy_(torch.from_numpy(np.array(named["head.weight"])))
        model.head.bias.copy_(torch.from_numpy(np.array(named["head.bias"])))


def freeze_norm_statistics(model: nn.Module) -> None:
    """Batch norms in eval mode (their statistics held, their scale and shift still trained): fine-tuning
    from folded weights, whose statistics are the identity, keeps the function it starts from."""
    for m in model.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.eval()


def export_onnx(model: BandNet, path, input_hw: tuple[int, int]) -> None:
    """Write the model as ONNX (TorchScript-based exporter: torch 2.13 without onnxscript)."""
    import warnings

    model = model.eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(model, torch.zeros(1, 3, *input_hw), str(path), input_names=["images"],
                          output_names=["band_outline"], dynamo=False, opset_version=17)
