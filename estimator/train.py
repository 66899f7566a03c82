"""``estimate train``: BandNet trained on a YOLO segmentation dataset, exported to ONNX with a model card.

Data: the Ultralytics layout (``estimator.yolo_data``; what ``synth scene
--format yolo`` writes, 6:2:2 train/val/test), class 0 the window band, one
polygon per car. Targets at the network's output resolution: the band (the
union of the polygons) and its outline (where a car's band nears the next
car's: what keeps neighbouring cars apart).

Augmentation (training split only), the seed paper's: HSV hue 0.015,
saturation 0.7, value 0.4; translate 0.1; scale 0.5; horizontal flip 0.5;
mosaic 1.0; no rotation, shear or vertical flip. Ours for this domain: glare
blobs, exposure changes, defocus and motion blur, sensor noise, JPEG.

Deterministic with ``seed`` (torch and numpy generators seeded, one thread
order); early stopping on the validation band IoU with ``patience``;
``last.pt`` every epoch and ``best.pt`` on improvement, ``resume`` continues
from ``last.pt``; ``metrics.csv`` and ``curves.png``; the best weights go to
``model.onnx`` with ``model.json`` (data, command, seed, metrics, date,
training time).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
import torch

from calib.errors import InputError
from estimator.learned import INFERENCE_MARGIN_PX, MODEL_CARD, MODEL_FILE, OUTLINE_REACH_OUT_PX, downscale, preprocess
from estimator.net import BandNet, export_onnx, freeze_norm_statistics, load_onnx_weights
from estimator.evaluate import segmentation_metrics
from estimator.yolo_data import instance_map, yolo_items

__all__ = ["SEPARATOR_REACH", "TrainOptions", "load_sample", "targets", "train"]

SEPARATOR_REACH = OUTLINE_REACH_OUT_PX  # output pixels: a band pixel this near another car's is on the separator


@dataclass(frozen=True)
class TrainOptions:
    data: tuple[Path, ...]  # one or more datasets, their splits pooled
    out: Path
    epochs: int = 40
    patience: int = 8
    imgsz: int = 640  # input width; the height keeps 16:9
    batch: int = 8
    lr: float = 3e-3
    width: int = 16
    seed: int = 0
    resume: bool = False
    init: Path | None = None  # start from this exported model's weights (model.onnx: fine-tuning)
    max_steps: int | None = None  # per epoch (smoke tests)
    threads: int = 2
    time_limit_s: float | None = None  # no epoch starts after this much training time
    command: str = ""

    @property
    def input_hw(self) -> tuple[int, int]:
        h = int(round(self.imgsz * 9 / 16 / 8)) * 8
        return h, self.imgsz


def load_sample(item, input_hw) -> tuple[np.ndarray, np.ndarray]:
    """Image (H, W, 3) BGR at the input size and its instance-id map (H, W) uint16 (0: none)."""
    img = cv2.imread(str(item.image), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{item.image}: not a readable image")
    ids, _ = instance_map(item.label, img.shape[:2])
    H, W = input_hw
    return (downscale(img, (W, H)),
            cv2.resize(ids, (W, H), interpolation=cv2.INTER_NEAREST))


def targets(ids: np.ndarray) -> np.ndarray:
    """(2, H/2, W/2) float32: band, and what separates each car from the next, at the output resolution.

    The separator is every band pixel with another car's pixel within
    ``SEPARATOR_REACH`` output pixels: where two cars' bands nearly touch. A
    band's outer border is not marked, so that a far band two or three
    pixels tall keeps its core.
    """
    H, W = ids.shape
    small = cv2.resize(ids, ((W + 1) // 2, (H + 1) // 2), interpolation=cv2.INTER_NEAREST)
    band = small > 0
    k = np.ones((2 * SEPARATOR_REACH + 1,) * 2, np.uint8)
    hi = cv2.dilate(small, k)  # the largest car id near each pixel
    lo = cv2.erode(np.where(band, small, np.iinfo(np.uint16).max).astype(np.uint16), k)  # the smallest
    return np.stack([band, band & ((hi != small) | (lo != small))]).astype(np.float32)


# ------------------------------------------------------------------ augmentation


def _affine(img, ids, rng, scale=0.5, translate=0.1):
    H, W = ids.shape
    s = rng.uniform(1 - scale, 1 + scale)
    tx, ty = rng.uniform(-translate, translate) * W, rng.uniform(-translate, translate) * H
    M = np.array([[s, 0, (1 - s) * W / 2 + tx], [0, s, (1 - s) * H / 2 + ty]], np.float32)
    img = cv2.warpAffine(img, M, (W, H), flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114))
    ids = cv2.warpAffine(ids, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0)
    return img, ids


def _mosaic(samples, rng):
    """Four samples around a random centre of a double-size canvas, cropped back to one (Ultralytics' mosaic)."""
    H, W = samples[0][1].shape
    canvas = np.full((2 * H, 2 * W, 3), 114, np.uint8)
    ids = np.zeros((2 * H, 2 * W), np.uint16)
    offset = 0
    for k, (im, lab) in enumerate(samples):
        y, x = (k // 2) * H, (k % 2) * W
        canvas[y:y + H, x:x + W] = im
        ids[y:y + H, x:x + W] = np.where(lab > 0, lab.astype(np.uint32) + offset, 0).astype(np.uint16)
        offset += int(lab.max())
    cy, cx = int(rng.uniform(0.5 * H, 1.5 * H)), int(rng.uniform(0.5 * W, 1.5 * W))
    y0, x0 = cy - H // 2, cx - W // 2
    return canvas[y0:y0 + H, x0:x0 + W].copy(), ids[y0:y0 + H, x0:x0 + W].copy()


def _hsv(img, rng, h=0.015, s=0.7, v=0.4):
    gains = rng.uniform(-1, 1, 3) * [h, s, v] + 1
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    lut_h = ((np.arange(256) * gains[0]) % 180).astype(np.uint8)
    lut_s = np.clip(np.arange(256) * gains[1], 0, 255).astype(np.uint8)
    lut_v = np.clip(np.arange(256) * gains[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge([cv2.LUT(hsv[..., 0], lut_h), cv2.LUT(hsv[..., 1], lut_s), cv2.LUT(hsv[..., 2], lut_v)])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def _domain(img, rng):
    """Glare blobs, exposure, defocus or motion blur, noise, JPEG: what tunnels and cameras do."""
    H, W = img.shape[:2]
    out = img.astype(np.float32)
    if rng.uniform() < 0.3:  # headlights, lamps: saturated blobs with a halo
        for _ in range(rng.integers(1, 4)):
            c = (int(rng.uniform(0, W)), int(rng.uniform(0, H)))
            r = int(rng.uniform(2, 0.04 * W))
            blob = np.zeros((H, W), np.float32)
            cv2.circle(blob, c, r, 1.0, -1)
            blob = cv2.GaussianBlur(blob, (0, 0), r * 0.8 + 1)
            out += 255 * 2.0 * blob[..., None]
    if rng.uniform() < 0.5:
        out *= rng.uniform(0.5, 1.5)
    out = np.clip(out, 0, 255)
    if rng.uniform() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.3, 1.5))
    elif rng.uniform() < 0.2:
        n = int(rng.integers(3, 9))
        k = np.zeros((n, n), np.float32)
        k[n // 2] = 1.0 / n
        M = cv2.getRotationMatrix2D((n / 2 - 0.5, n / 2 - 0.5), rng.uniform(0, 180), 1.0)
        k = cv2.warpAffine(k, M, (n, n))
        out = cv2.filter2D(out, -1, k / max(k.sum(), 1e-6))
    if rng.uniform() < 0.5:
        out = out + rng.normal(0, rng.uniform(1, 8), out.shape)
    out = np.clip(out, 0, 255).astype(np.uint8)
    if rng.uniform() < 0.5:
        ok, enc = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.uniform(40, 95))])
        out = cv2.imdecode(enc, cv2.IMREAD_COLOR)
    return out


def augment(samples, rng):
    """One training sample from four loaded ones (mosaic) and the paper's and our augmentations."""
    img, ids = _mosaic(samples, rng)
    img, ids = _affine(img, ids, rng)
    if rng.uniform() < 0.5:
        img, ids = img[:, ::-1].copy(), ids[:, ::-1].copy()
    return _domain(_hsv(img, rng), rng), ids


# ------------------------------------------------------------------ training


def _loss(logits, target):
    band, outline = logits[:, 0], logits[:, 1]
    tb, to = target[:, 0], target[:, 1]
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    p = torch.sigmoid(band)
    dice = 1 - (2 * (p * tb).sum() + 1) / (p.sum() + tb.sum() + 1)
    return bce(band, tb) + dice + bce(outline, to, pos_weight=torch.tensor(5.0))


def _batch(images, ids_list):
    x = np.concatenate([preprocess(im, im.shape[:2]) for im in images])
    y = np.stack([targets(ids) for ids in ids_list])
    return torch.from_numpy(x), torch.from_numpy(y)


@torch.no_grad()
def _evaluate(model, samples, batch) -> dict:
    """Band IoU, MIoU and MPA (two classes) and the loss over a split."""
    model.eval()
    conf = np.zeros((2, 2), np.int64)
    losses = []
    for i in range(0, len(samples), batch):
        x, y = _batch([s[0] for s in samples[i:i + batch]], [s[1] for s in samples[i:i + batch]])
        out = model(x)
        losses.append(float(_loss(out, y)) * len(x))
        pred = (torch.sigmoid(out[:, 0]) > 0.5).numpy()
        truth = y[:, 0].numpy() > 0.5
        conf += np.array([[np.sum(~truth & ~pred), np.sum(~truth & pred)], [np.sum(truth & ~pred), np.sum(truth & pred)]])
    m = segmentation_metrics(conf)
    return {"loss": sum(losses) / max(len(samples), 1), "band_iou": float(np.nan_to_num(m["iou_band"])),
            "miou": m["miou"], "mpa": m["mpa"]}


def _curves(history: list[dict], path: Path) -> None:
    """Loss and validation IoU per epoch, drawn with OpenCV (no plotting library needed)."""
    W, H, m = 640, 360, 40
    img = np.full((H, W, 3), 255, np.uint8)
    if len(history) >= 1:
        ep = np.array([h["epoch"] for h in history], np.float64)
        for key, colour, lo, hi in (("train_loss", (200, 60, 0), 0.0, max(max(h["train_loss"] for h in history), 1e-6)),
                                    ("val_loss", (0, 120, 255), 0.0, max(max(h["val_loss"] for h in history), 1e-6)),
                                    ("val_band_iou", (0, 160, 0), 0.0, 1.0)):
            vals = np.array([h[key] for h in history], np.float64)
            xs = m + (ep - ep.min()) / max(ep.max() - ep.min(), 1) * (W - 2 * m)
            ys = H - m - (vals - lo) / (hi - lo) * (H - 2 * m)
            cv2.polylines(img, [np.stack([xs, ys], -1).astype(np.int32)], False, colour, 2)
            cv2.putText(img, key, (m + 10, m + 20 * (1 + ["train_loss", "val_loss", "val_band_iou"].index(key))),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
    cv2.rectangle(img, (m, m), (W - m, H - m), (0, 0, 0), 1)
    cv2.putText(img, "epoch", (W // 2 - 20, H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def train(opt: TrainOptions, log=None) -> dict:
    """Train, early-stop, export; returns the model card. Progress goes to ``log`` (default: stderr)."""
    log = sys.stderr if log is None else log
    torch.manual_seed(opt.seed)
    torch.set_num_threads(opt.threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    out = Path(opt.out)
    out.mkdir(parents=True, exist_ok=True)
    datasets = [Path(d) for d in ((opt.data,) if isinstance(opt.data, (str, Path)) else opt.data)]
    items = [i for d in datasets for i in yolo_items(d)]
    split = {s: [i for i in items if i.split == s] for s in ("train", "val", "test")}
    named = ", ".join(map(str, datasets))
    if not split["train"]:
        raise InputError(f"{named}: no training images (images/train/)")
    if not split["val"]:
        raise InputError(f"{named}: no validation images (images/val/): early stopping needs them")
    hw = opt.input_hw
    t0 = time.perf_counter()
    loaded = {s: [load_sample(i, hw) for i in v] for s, v in split.items()}
    log.write(f"data: {len(loaded['train'])} train, {len(loaded['val'])} val, {len(loaded['test'])} test frames "
              f"at {hw[1]}x{hw[0]} ({time.perf_counter() - t0:.1f} s)\n")
    model = BandNet(opt.width)
    if opt.init is not None and not opt.resume:
        load_onnx_weights(model, opt.init)
        log.write(f"starting from {opt.init}\n")
    optim = torch.optim.AdamW(model.parameters(), lr=opt.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, T_max=max(opt.epochs, 1))
    history, best, start, bad, spent = [], -1.0, 0, 0, 0.0
    last = out / "last.pt"
    if opt.resume:
        if not last.is_file():
            raise InputError(f"{last}: nothing to resume from")
        ck = torch.load(last, weights_only=False)
        model.load_state_dict(ck["model"])
        optim.load_state_dict(ck["optim"])
        sched.load_state_dict(ck["sched"])
        history, best, start, bad, spent = ck["history"], ck["best"], ck["epoch"] + 1, ck["bad"], ck["spent_s"]
        log.write(f"resuming after epoch {ck['epoch']} (best val band IoU {best:.4f})\n")
    n_train = len(loaded["train"])
    for epoch in range(start, opt.epochs):
        if opt.time_limit_s is not None and spent >= opt.time_limit_s:
            log.write(f"time limit: {spent / 60:.1f} min of training\n")
            break
        t_ep = time.perf_counter()
        rng = np.random.default_rng([opt.seed, epoch])
        torch.manual_seed(opt.seed * 1000 + epoch)
        model.train()
        if opt.init is not None:
            freeze_norm_statistics(model)
        order = rng.permutation(n_train)
        steps = max(1, n_train // opt.batch)
        if opt.max_steps is not None:
            steps = min(steps, opt.max_steps)
        losses = []
        for step in range(steps):
            idx = order[(step * opt.batch + np.arange(opt.batch)) % n_train]
            pairs = [augment([loaded["train"][j] for j in [i, *rng.integers(0, n_train, 3)]], rng) for i in idx]
            x, y = _batch([p[0] for p in pairs], [p[1] for p in pairs])
            loss = _loss(model(x), y)
            optim.zero_grad()
            loss.backward()
            optim.step()
            losses.append(float(loss.detach()))
            log.write(f"\repoch {epoch + 1}/{opt.epochs} step {step + 1}/{steps} loss {np.mean(losses):.4f}")
            log.flush()
        sched.step()
        val = _evaluate(model, loaded["val"], opt.batch)
        spent += time.perf_counter() - t_ep
        row = {"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val["loss"],
               "val_band_iou": val["band_iou"], "val_miou": val["miou"], "val_mpa": val["mpa"],
               "lr": optim.param_groups[0]["lr"], "seconds": round(spent, 1)}
        history.append(row)
        log.write(f"  val band IoU {val['band_iou']:.4f} MIoU {val['miou']:.4f} MPA {val['mpa']:.4f}\n")
        improved = val["band_iou"] > best
        if improved:
            best, bad = val["band_iou"], 0
            torch.save(model.state_dict(), out / "best.pt")
        else:
            bad += 1
        torch.save({"model": model.state_dict(), "optim": optim.state_dict(), "sched": sched.state_dict(),
                    "history": history, "best": best, "epoch": epoch, "bad": bad, "spent_s": spent}, last)
        _write_metrics(history, out)
        if bad >= opt.patience:
            log.write(f"early stop: no better validation band IoU for {opt.patience} epochs\n")
            break
    model.load_state_dict(torch.load(out / "best.pt", weights_only=True))
    test = _evaluate(model, loaded["test"], opt.batch) if loaded["test"] else None
    p, q = INFERENCE_MARGIN_PX  # exported for the frame inside its mirrored margins
    export_onnx(model, out / MODEL_FILE, (hw[0] + 2 * q, hw[1] + 2 * p))
    card = {"model": "BandNet", "width": opt.width, "parameters": sum(p.numel() for p in model.parameters()),
            "input_hw": list(hw), "margin_px": list(INFERENCE_MARGIN_PX), "threshold": 0.5, "data": [str(d) for d in datasets], "frames": {s: len(v) for s, v in loaded.items()},
            "command": opt.command, "seed": opt.seed, "epochs_run": len(history),
            "best_val_band_iou": best, "test": test, "training_s": round(spent, 1),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "torch": torch.__version__}
    tmp = out / (MODEL_CARD + ".tmp")
    tmp.write_text(json.dumps(card, indent=2) + "\n")
    tmp.replace(out / MODEL_CARD)
    return card


def _write_metrics(history: list[dict], out: Path) -> None:
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(history[0]))
        w.writeheader()
        w.writerows(history)
    _curves(history, out / "curves.png")
