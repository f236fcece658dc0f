#!/usr/bin/env python3
"""Trains the default esd-replay models on `esd-replay export` output, exports them to ONNX and
writes their model cards (docs/design.md#model-contract).

* trajectory: the paper's behaviour-cloning CNN-MLP. Input `frames` [1, 9, 128, 128]: the frames at
  t-2 s, t-1 s and t (oldest first) stacked on channels; output `points` [1, 6, 2]: the 6 points of the
  optimal dissection trajectory in model-input pixels of the 128 x 128 frame.
* confidence: a small encoder-decoder. Input `image` [1, 3, 224, 224]; output `confidence`
  [1, 1, 224, 224], the raw regression of the 0..255 confidence map (no sigmoid), trained with the
  paper's weighted MSE (weight 10 where the ground truth is 0).

Preprocessing is the one the Rust side does: the full frame resized to the model size with PIL's
bilinear filter (uint8 out), RGB order, then ((x * scale) - mean) / std per channel.

Usage: python train.py --data DIR --out ../models   (DIR holds one `esd-replay export` per
subfolder, or is one export). See train.sh for the whole pipeline.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

SEED = 20240
TRAJ_SIZE = 128
CONF_SIZE = 224
POINTS = 6
FRAMES = 3
FRAME_INTERVAL_NS = 1_000_000_000
SCALE = 1.0 / 255.0
# ImageNet statistics for both models (the confidence card requires them; the trajectory model uses
# the same so that one set of numbers serves both).
MEAN = [0.485, 0.456, 0.406]
STD = [0.229, 0.224, 0.225]
OPSET = 17
VERSION = "1"


# --------------------------------------------------------------------------------------------------
# preprocessing (must match crates/esd-model/src/preprocess.rs)

def load_resized(path: Path, width: int, height: int) -> np.ndarray:
    """The frame at `path` as RGB, resized with PIL bilinear to width x height: uint8 [H, W, 3]."""
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB").resize((width, height), Image.BILINEAR), dtype=np.uint8)


def normalize(u8: torch.Tensor) -> torch.Tensor:
    """uint8 [..., 3k, H, W] (RGB planes, k frames) -> float32 ((x * scale) - mean) / std."""
    c = u8.shape[-3]
    mean = torch.tensor(MEAN * (c // 3), dtype=torch.float32).view(c, 1, 1)
    std = torch.tensor(STD * (c // 3), dtype=torch.float32).view(c, 1, 1)
    return (u8.float() * SCALE - mean) / std


# --------------------------------------------------------------------------------------------------
# data

def find_exports(root: Path) -> list[Path]:
    if (root / "trajectories.json").is_file():
        return [root]
    found = sorted(p.parent for p in root.glob("*/trajectories.json"))
    if not found:
        sys.exit(f"no trajectories.json in {root} or its subfolders")
    return found


def context_indices(timestamps: list[int], i: int, frames: int = FRAMES) -> list[int]:
    """Indices of the frames at t-(frames-1) s .. t (oldest first) for frame i of a clip whose
    annotated frames have the given sorted timestamps: for each k, the latest frame at or before
    t - k s (half a second of slack); the earliest frame of the clip where there is none."""
    out = []
    t = timestamps[i]
    for k in range(frames - 1, -1, -1):
        want = t - k * FRAME_INTERVAL_NS + FRAME_INTERVAL_NS // 2
        j = 0
        for jj in range(i + 1):
            if timestamps[jj] <= want:
                j = jj
        out.append(j)
    return out


def load_dataset(exports: list[Path]):
    """Per split: trajectory inputs (uint8 [N, 9, 128, 128]) and targets ([N, 6, 2], 128 px),
    confidence inputs (uint8 [N, 3, 224, 224]) and targets (float32 [N, 1, 224, 224], 0..255)."""
    splits = {s: {"frames": [], "points": [], "image": [], "gt": [], "names": []} for s in ("training", "validation")}
    gt_rendered = 0
    for ex in exports:
        meta = json.loads((ex / "trajectories.json").read_text())
        clips: dict[str, list[str]] = {}
        for name, e in meta.items():
            clips.setdefault(e.get("clip") or "", []).append(name)
        for clip, names in sorted(clips.items()):
            names.sort(key=lambda n: meta[n]["image_timestamp_ns"])
            ts = [meta[n]["image_timestamp_ns"] for n in names]
            small = {n: load_resized(ex / meta[n]["image"], TRAJ_SIZE, TRAJ_SIZE) for n in names}
            for i, name in enumerate(names):
                e = meta[name]
                if not e["resampled"]:
                    continue
                s = splits[e["split"]]
                ctx = context_indices(ts, i)
                s["frames"].append(np.concatenate([small[names[j]].transpose(2, 0, 1) for j in ctx], 0))
                pts = np.asarray(e["resampled"][0], dtype=np.float32)  # the first GT trajectory
                assert pts.shape == (POINTS, 2), pts.shape
                pts[:, 0] *= TRAJ_SIZE / e["image_width"]
                pts[:, 1] *= TRAJ_SIZE / e["image_height"]
                s["points"].append(pts)
                s["image"].append(load_resized(ex / e["image"], CONF_SIZE, CONF_SIZE).transpose(2, 0, 1))
                # GT at the model resolution: rendered by `esd-replay gt --resolution 224x224` from the
                # scaled annotation (as the Rust eval does) where train.sh made it, else the exported
                # full-size map resized with PIL bilinear.
                rendered = ex / "gt224" / f"{e['image_timestamp_ns']}.png"
                if rendered.is_file():
                    with Image.open(rendered) as g:
                        gt = np.asarray(g.convert("L"), dtype=np.float32)
                    gt_rendered += 1
                else:
                    with Image.open(ex / e["annotation"]) as g:
                        gt = np.asarray(g.convert("L").resize((CONF_SIZE, CONF_SIZE), Image.BILINEAR), dtype=np.float32)
                assert gt.shape == (CONF_SIZE, CONF_SIZE)
                s["gt"].append(gt[None])
                s["names"].append(name)
    out = {}
    for split, s in splits.items():
        if not s["names"]:
            sys.exit(f"no {split} frames in {[str(e) for e in exports]}")
        out[split] = {
            "frames": torch.from_numpy(np.stack(s["frames"])),
            "points": torch.from_numpy(np.stack(s["points"])),
            "image": torch.from_numpy(np.stack(s["image"])),
            "gt": torch.from_numpy(np.stack(s["gt"])),
            "names": s["names"],
        }
    total = sum(len(s["names"]) for s in out.values())
    print(f"data: {len(out['training']['names'])} training / {len(out['validation']['names'])} validation frames "
          f"from {len(exports)} exports; GT at 224 rendered by esd-replay for {gt_rendered}/{total}")
    return out


# --------------------------------------------------------------------------------------------------
# models

def conv_bn(cin: int, cout: int, k: int = 3, stride: int = 1) -> nn.Sequential:
    """Conv (padding k//2 for odd k, none for a k == stride patchify conv), BatchNorm, ReLU."""
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2 if k % 2 else 0, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class TrajectoryNet(nn.Module):
    """BC CNN-MLP: a stride-4 patchify conv (128 -> 32), two stride-2 stages of two 3x3 conv blocks
    (32 -> 8), a 1x1 bottleneck, flatten, a 2-layer MLP -> 6 x 2. The MLP predicts offsets from the
    frame centre in units of the frame size; the output is in model-input pixels."""

    def __init__(self, frames: int = FRAMES, points: int = POINTS, size: int = TRAJ_SIZE):
        super().__init__()
        self.points, self.size = points, size
        self.cnn = nn.Sequential(
            conv_bn(3 * frames, 32, 4, 4),                   # 32 x 32
            conv_bn(32, 64, 3, 2), conv_bn(64, 64),          # 16 x 16
            conv_bn(64, 128, 3, 2), conv_bn(128, 128),       # 8 x 8
            conv_bn(128, 32, 1),
        )
        self.mlp = nn.Sequential(
            nn.Flatten(), nn.Linear(32 * (size // 16) ** 2, 256), nn.ReLU(inplace=True), nn.Dropout(0.1),
            nn.Linear(256, points * 2),
        )

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        x = self.mlp(self.cnn(frames))
        return (x.view(-1, self.points, 2) + 0.5) * self.size


def up2(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)


class ConfidenceNet(nn.Module):
    """A small encoder-decoder (FPN-style): a stride-4 patchify conv (224 -> 56), stride-2 stages to
    28 and 14, a top-down path with 1x1 laterals added at 28 and 56, a 1-channel head at 56 upsampled
    x4 (bilinear) to 224, as RCMNet's head predicts at 4x its feature grid and upsamples to the input.
    The head's output is multiplied by the card's scale (255): the net regresses 0..255 directly
    (raw, no sigmoid). Fully convolutional: trained on crops, run on the whole 224 x 224 frame."""

    def __init__(self, width: int = 24, out_scale: float = 255.0):
        super().__init__()
        self.out_scale = out_scale
        w = width
        self.stem = nn.Sequential(conv_bn(3, w, 4, 4), conv_bn(w, w))            # 56
        self.e2 = nn.Sequential(conv_bn(w, 2 * w, 3, 2), conv_bn(2 * w, 2 * w))  # 28
        self.e3 = nn.Sequential(conv_bn(2 * w, 4 * w, 3, 2), conv_bn(4 * w, 4 * w), conv_bn(4 * w, 4 * w))  # 14
        self.lat1 = nn.Conv2d(w, w, 1)
        self.lat2 = nn.Conv2d(2 * w, w, 1)
        self.lat3 = nn.Conv2d(4 * w, w, 1)
        self.d2 = conv_bn(w, w)
        self.d1 = nn.Sequential(conv_bn(w, w), conv_bn(w, w))
        self.head = nn.Conv2d(w, 1, 1)
        # start at (almost) zero everywhere: a random head times 255 starts with a huge loss that
        # costs the short CPU run most of its steps
        nn.init.normal_(self.head.weight, std=1e-3)
        nn.init.zeros_(self.head.bias)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        a = self.stem(image)
        b = self.e2(a)
        c = self.e3(b)
        y = self.d2(up2(self.lat3(c)) + self.lat2(b))
        y = self.d1(up2(y) + self.lat1(a))
        y = F.interpolate(self.head(y), scale_factor=4.0, mode="bilinear", align_corners=False)
        return y * self.out_scale


def weighted_mse(pred: torch.Tensor, gt: torch.Tensor, zero_weight: float = 10.0) -> torch.Tensor:
    """The paper's weighted MSE: mean of w * (gt - pred)^2 with w = 10 where gt == 0, else 1."""
    w = torch.where(gt == 0, torch.full_like(gt, zero_weight), torch.ones_like(gt))
    return (w * (gt - pred) ** 2).mean()


# --------------------------------------------------------------------------------------------------
# training

def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def batches(n: int, bs: int, gen: torch.Generator, shuffle: bool):
    idx = torch.randperm(n, generator=gen) if shuffle else torch.arange(n)
    for i in range(0, n, bs):
        yield idx[i:i + bs]


def augment_pair(x: torch.Tensor, gen: torch.Generator, gain_range: float = 0.15) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample brightness/contrast jitter on uint8 -> float [0, 255] images, and the flip mask."""
    n = x.shape[0]
    gain = 1.0 + (torch.rand(n, 1, 1, 1, generator=gen) * 2 - 1) * gain_range
    bias = (torch.rand(n, 1, 1, 1, generator=gen) * 2 - 1) * 12.0
    flip = torch.rand(n, generator=gen) < 0.5
    return (x.float() * gain + bias).clamp(0, 255), flip


def norm_float(x: torch.Tensor) -> torch.Tensor:
    c = x.shape[1]
    mean = torch.tensor(MEAN * (c // 3)).view(1, c, 1, 1)
    std = torch.tensor(STD * (c // 3)).view(1, c, 1, 1)
    return (x * SCALE - mean) / std


def train_trajectory(data, epochs: int, bs: int, lr: float, log) -> tuple[nn.Module, dict]:
    seed_everything(SEED)
    gen = torch.Generator().manual_seed(SEED)
    model = TrajectoryNet()
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    tr, va = data["training"], data["validation"]
    steps = epochs * math.ceil(len(tr["names"]) / bs)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    val_x = normalize(va["frames"])
    history = []
    t0 = time.time()
    for ep in range(epochs):
        model.train()
        tot, cnt = 0.0, 0
        for idx in batches(len(tr["names"]), bs, gen, True):
            x, flip = augment_pair(tr["frames"][idx], gen)
            y = tr["points"][idx].clone()
            x[flip] = x[flip].flip(-1)
            y[flip, :, 0] = TRAJ_SIZE - y[flip, :, 0]
            pred = model(norm_float(x))
            loss = F.mse_loss(pred, y)  # squared 128-px units, mean over the 12 coordinates
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += loss.item() * len(idx)
            cnt += len(idx)
        model.eval()
        with torch.no_grad():
            pv = model(val_x)
            val_mse = F.mse_loss(pv, va["points"]).item()
            dist = (pv - va["points"]).norm(dim=-1)
            val_ade, val_fde = dist.mean().item(), dist[:, -1].mean().item()
        history.append({"epoch": ep + 1, "train_mse": tot / cnt, "val_mse": val_mse, "val_ade_128px": val_ade, "val_fde_128px": val_fde})
        if ep == 0 or (ep + 1) % 5 == 0 or ep + 1 == epochs:
            log(f"trajectory epoch {ep + 1:3d}/{epochs}: train MSE {tot / cnt:8.2f}  val MSE {val_mse:8.2f}  "
                f"val mean point error {val_ade:6.2f} px, last point {val_fde:6.2f} px (128x128)  [{time.time() - t0:5.0f} s]")
    # the baseline a model must beat: predicting the mean training trajectory for every frame
    mean_pts = tr["points"].mean(0, keepdim=True)
    base = (mean_pts - va["points"]).norm(dim=-1)
    summary = dict(history[-1], seconds=round(time.time() - t0, 1),
                   baseline_mean_trajectory_val_mse=F.mse_loss(mean_pts.expand_as(va["points"]), va["points"]).item(),
                   baseline_mean_trajectory_val_ade_128px=base.mean().item())
    return model, summary


def random_crops(x: torch.Tensor, y: torch.Tensor, crop: int, gen: torch.Generator, on_margin: float = 2 / 3):
    """Square crops (offsets multiples of 4, the stem's stride) of images x and maps y; with
    probability `on_margin` centred on a random pixel inside the safety margin (GT > 0), else anywhere."""
    n, size = x.shape[0], x.shape[-1]
    xs, ys = [], []
    for i in range(n):
        inside = (y[i, 0] > 0).nonzero()
        if len(inside) and torch.rand(1, generator=gen).item() < on_margin:
            cy, cx = inside[torch.randint(len(inside), (1,), generator=gen).item()].tolist()
            oy = min(max(cy - crop // 2, 0), size - crop)
            ox = min(max(cx - crop // 2, 0), size - crop)
        else:
            oy = torch.randint(size - crop + 1, (1,), generator=gen).item()
            ox = torch.randint(size - crop + 1, (1,), generator=gen).item()
        oy, ox = oy - oy % 4, ox - ox % 4
        xs.append(x[i, :, oy:oy + crop, ox:ox + crop])
        ys.append(y[i, :, oy:oy + crop, ox:ox + crop])
    return torch.stack(xs), torch.stack(ys)


def train_confidence(data, epochs: int, bs: int, lr: float, crop: int, log) -> tuple[nn.Module, dict]:
    seed_everything(SEED + 1)
    gen = torch.Generator().manual_seed(SEED + 1)
    model = ConfidenceNet()
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    tr, va = data["training"], data["validation"]
    steps = epochs * math.ceil(len(tr["names"]) / bs)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    history = []
    t0 = time.time()
    for ep in range(epochs):
        model.train()
        tot, cnt = 0.0, 0
        for idx in batches(len(tr["names"]), bs, gen, True):
            x, y = tr["image"][idx], tr["gt"][idx]
            if crop and crop < CONF_SIZE:
                x, y = random_crops(x, y, crop, gen)
            x, flip = augment_pair(x, gen)
            y = y.clone()
            x[flip] = x[flip].flip(-1)
            y[flip] = y[flip].flip(-1)
            vflip = torch.rand(len(idx), generator=gen) < 0.5
            x[vflip] = x[vflip].flip(-2)
            y[vflip] = y[vflip].flip(-2)
            pred = model(norm_float(x))
            loss = weighted_mse(pred, y)
            opt.zero_grad()
            # the loss is on the 0..255 scale (as reported); the gradient is scaled to 0..1 units
            (loss / 255.0 ** 2).backward()
            opt.step()
            sched.step()
            tot += loss.item() * len(idx)
            cnt += len(idx)
        if (ep + 1) % 3 and ep + 1 != epochs and ep:
            log(f"confidence epoch {ep + 1:3d}/{epochs}: train wMSE {tot / cnt:8.1f} (crops)  [{time.time() - t0:5.0f} s]")
            continue
        ev = eval_confidence(model, va)
        history.append({"epoch": ep + 1, "train_weighted_mse_crops": tot / cnt, **ev})
        log(f"confidence epoch {ep + 1:3d}/{epochs}: train wMSE {tot / cnt:8.1f} (crops)  val wMSE {ev['val_weighted_mse']:8.1f}  "
            f"val MSE {ev['val_mse']:7.1f}  val MAE {ev['val_mae']:5.2f}  val IoU {ev['val_iou']:.3f}  [{time.time() - t0:5.0f} s]")
    summary = dict(history[-1], seconds=round(time.time() - t0, 1),
                   baseline_all_zero_val_mse=(va["gt"] ** 2).mean().item(),
                   baseline_all_zero_val_mae=va["gt"].mean().item())
    return model, summary


@torch.no_grad()
def eval_confidence(model: nn.Module, split) -> dict:
    model.eval()
    wmse = mse = mae = inter = union = 0.0
    n = len(split["names"])
    for idx in batches(n, 16, None, False):
        p = model(normalize(split["image"][idx]))
        g = split["gt"][idx]
        wmse += weighted_mse(p, g).item() * len(idx)
        mse += F.mse_loss(p, g).item() * len(idx)
        mae += (p - g).abs().mean().item() * len(idx)
        pm, gm = p > 0.5 * 255, g > 0.5 * 255  # margin IoU as docs/design.md#metrics: both above half confidence
        inter += (pm & gm).sum().item()
        union += (pm | gm).sum().item()
    return {"val_weighted_mse": wmse / n, "val_mse": mse / n, "val_mae": mae / n, "val_iou": inter / max(union, 1)}


# --------------------------------------------------------------------------------------------------
# export

def export_onnx(model: nn.Module, example: torch.Tensor, path: Path, input_name: str, output_name: str) -> float:
    """Static-shape ONNX (TorchScript exporter, BN folded), checked with onnx.checker and compared
    with PyTorch through onnxruntime. Returns the max abs difference."""
    import onnx
    import onnxruntime as ort

    model.eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(model, (example,), str(path), dynamo=False, opset_version=OPSET,
                      input_names=[input_name], output_names=[output_name], do_constant_folding=True)
    m = onnx.load(str(path))
    onnx.checker.check_model(m, full_check=True)
    with torch.no_grad():
        ref = model(example).numpy()
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run([output_name], {input_name: example.numpy()})[0]
    assert got.shape == ref.shape, (got.shape, ref.shape)
    return float(np.abs(got - ref).max())


def write_card(path: Path, card: dict) -> None:
    path.write_text(json.dumps(card, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="an `esd-replay export` folder, or a folder of them")
    ap.add_argument("--out", type=Path, required=True, help="where trajectory.onnx/.json and confidence.onnx/.json go")
    ap.add_argument("--task", choices=["all", "trajectory", "confidence"], default="all")
    ap.add_argument("--epochs-trajectory", type=int, default=40)
    ap.add_argument("--epochs-confidence", type=int, default=45)
    ap.add_argument("--confidence-crop", type=int, default=112,
                    help="train the confidence model on square crops of this size (a multiple of 4; 224: whole frames)")
    ap.add_argument("--trained-on", default="", help="the data's provenance, written into the cards")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    logf = open(args.out / "training-log.txt", "w") if args.out.is_dir() else None

    def log(msg: str) -> None:
        print(msg, flush=True)
        if logf:
            logf.write(msg + "\n")
            logf.flush()

    t0 = time.time()
    data = load_dataset(find_exports(args.data))
    log(f"loaded in {time.time() - t0:.0f} s: {len(data['training']['names'])} training / "
        f"{len(data['validation']['names'])} validation frames; torch {torch.__version__}, {args.threads} threads, seed {SEED}")
    norm = {"scale": SCALE, "mean": MEAN, "std": STD}
    summaries = {}

    if args.task in ("all", "trajectory"):
        bs, lr = 32, 2e-3
        model, s = train_trajectory(data, args.epochs_trajectory, bs, lr, log)
        ex = normalize(data["validation"]["frames"][:1])
        s["onnx_max_abs_diff_vs_torch"] = export_onnx(model, ex, args.out / "trajectory.onnx", "frames", "points")
        s.update(epochs=args.epochs_trajectory, batch_size=bs, lr=lr)
        write_card(args.out / "trajectory.json", {
            "name": "esd-replay-bc-cnn-mlp-synth", "version": VERSION, "task": "trajectory",
            "input": "frames", "output": "points", "frames": FRAMES, "frame_interval_s": 1.0,
            "height": TRAJ_SIZE, "width": TRAJ_SIZE, "layout": "frames_on_channels_oldest_first",
            "normalization": norm, "points": POINTS, "coordinates": "model_input_pixels",
            "trained_on": args.trained_on,
        })
        summaries["trajectory"] = s
        log(f"trajectory: {json.dumps(s)}")

    if args.task in ("all", "confidence"):
        bs, lr = 8, 3e-3
        model, s = train_confidence(data, args.epochs_confidence, bs, lr, args.confidence_crop, log)
        ex = normalize(data["validation"]["image"][:1])
        s["onnx_max_abs_diff_vs_torch"] = export_onnx(model, ex, args.out / "confidence.onnx", "image", "confidence")
        s.update(epochs=args.epochs_confidence, batch_size=bs, lr=lr, crop=args.confidence_crop)
        write_card(args.out / "confidence.json", {
            "name": "esd-replay-encdec-synth", "version": VERSION, "task": "confidence",
            "input": "image", "output": "confidence", "height": CONF_SIZE, "width": CONF_SIZE,
            "normalization": norm, "scale": 255,
            "trained_on": args.trained_on,
        })
        summaries["confidence"] = s
        log(f"confidence: {json.dumps(s)}")

    for name in ("trajectory", "confidence"):
        p = args.out / f"{name}.onnx"
        if name in summaries:
            log(f"{p}: {p.stat().st_size / 1e6:.2f} MB")
    log(f"total {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
