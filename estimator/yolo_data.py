"""Ultralytics YOLO segmentation datasets: the layout and the label lines.

Layout (what ``synth scene --format yolo`` writes and labelling tools export)::

    DIR/images/{train,val,test}/NAME.jpg|png
    DIR/labels/{train,val,test}/NAME.txt     one line per instance polygon:
                                             ``class x1 y1 x2 y2 ...``, normalized to 0-1

A ``data.yaml`` may sit in DIR (class names); an image without a label file
has no instances. Coordinates: a normalized x of 0 is the image's left edge,
so pixel-centre coordinates are ``x * width - 0.5``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from calib.errors import InputError
from estimator.segment import rasterize

__all__ = ["IMAGE_SUFFIXES", "SPLITS", "YoloItem", "image_size", "instance_map", "read_label_file", "yolo_items"]

SPLITS = ("train", "val", "test")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


@dataclass(frozen=True)
class YoloItem:
    split: str
    image: Path
    label: Path | None  # None: no label file (an image without instances)


def yolo_items(root, splits=SPLITS) -> list[YoloItem]:
    """Every image of the dataset at ``root`` (sorted per split) with its label file."""
    root = Path(root)
    if not (root / "images").is_dir():
        raise InputError(f"{root}: not a YOLO dataset (no images/ folder)")
    items = []
    for split in splits:
        d = root / "images" / split
        if not d.is_dir():
            continue
        for img in sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            lab = root / "labels" / split / f"{img.stem}.txt"
            items.append(YoloItem(split, img, lab if lab.is_file() else None))
    if not items:
        raise InputError(f"{root}: no images under images/{{{','.join(splits)}}}/")
    return items


def read_label_file(path, width: int, height: int) -> list[tuple[int, np.ndarray]]:
    """``[(class_id, polygon (N, 2) in pixel-centre coordinates), ...]`` of one label file."""
    out = []
    p = Path(path)
    for i, line in enumerate(p.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            cls = int(parts[0])
            xy = np.array([float(x) for x in parts[1:]], np.float64)
        except ValueError:
            raise InputError(f"{p}:{i}: not a YOLO segmentation line (class x1 y1 x2 y2 ...)") from None
        if len(xy) < 6 or len(xy) % 2:
            raise InputError(f"{p}:{i}: a polygon needs at least 3 points (x y pairs), got {len(xy)} numbers")
        out.append((cls, xy.reshape(-1, 2) * [width, height] - 0.5))
    return out


def image_size(path) -> tuple[int, int]:
    """``(height, width)`` of an image file, from its header (no decoding)."""
    try:
        with Image.open(path) as im:
            w, h = im.size
    except (OSError, UnidentifiedImageError):
        raise InputError(f"{path}: not a readable image") from None
    return h, w


def instance_map(label_path, hw: tuple[int, int], class_id: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Instance ids (H, W) uint16 of one label file's polygons of ``class_id`` (1, 2, ... in file order;
    0: none; an earlier polygon keeps a pixel two share), and those polygons (pixel-centre coordinates)."""
    h, w = hw
    ids = np.zeros((h, w), np.uint16)
    polys = [p for cls, p in (read_label_file(label_path, w, h) if label_path else []) if cls == class_id]
    for k, poly in enumerate(polys, 1):
        ids[rasterize(poly, (h, w)) & (ids == 0)] = k
    return ids, polys
