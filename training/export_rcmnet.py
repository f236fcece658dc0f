#!/usr/bin/env python3
"""Exports the paper's RCMNet to ONNX, for real-size benchmarks of the confidence-map stage.

RCMNet (ETSM paper, section "Confidence Map-Based Safety Margin Prediction"):
* encoder: DINOv2 ViT-B/14 (timm `vit_base_patch14_dinov2`, built with `pretrained=False`: no
  download), LoRA of rank 4 on the q and v projections of every block. The LoRA weights are merged
  into the qkv weights before export (W_q += B_q A_q, W_v += B_v A_v; the paper's LoRA has no
  alpha/r scaling), so the graph is a plain ViT;
* features: the raw outputs (no final norm) of blocks 3, 6, 9 and 12; each block's patch tokens as a
  [768, H/14, W/14] map with its class token broadcast over the map and concatenated on channels
  (1536 channels);
* decoder: SegFormer-style All-MLP head: per level a 1x1 conv (1536 -> 384) + ReLU, upsampled
  (bilinear) to 4x the patch grid, concatenated (4 x 384), fused by a 1x1 conv (-> 384) + ReLU, a 1x1
  conv to 1 channel, upsampled (bilinear) to the input size. Output: the raw 0..255 regression.
  The graph evaluates the fusion conv on the patch grid before the upsampling (the same function,
  1/16 of its cost: `AllMLPHead.forward`), and has the attention's scale and the LayerScale gammas
  folded into the linear layers before them (`fold_for_inference`); `--self-test` checks both.

Weights: random (fixed seed) by default. `--dinov2 PATH` loads DINOv2 ViT-B/14 weights (the official
`dinov2_vitb14_pretrain.pth`, or a timm state dict / safetensors of `vit_base_patch14_dinov2`; the
position embedding is resampled to the export size by timm's checkpoint filter). `--checkpoint PATH`
loads the authors' RCMNet checkpoint: `w_a_###` / `w_b_###` LoRA weights (index 2i = q of block i,
2i+1 = v of block i) plus the head's state dict (`convs.N.conv.*`, `fusion_conv.conv.*`,
`conv_seg.*`, as the mmseg SegformerHead names them). A checkpoint without `--dinov2` gives a random
backbone with the trained LoRA and head: it warns.

Usage: python export_rcmnet.py --out-dir DIR [--sizes 224 532] [--dinov2 F] [--checkpoint F]
Writes DIR/rcmnet_<size>.onnx and a model card DIR/rcmnet_<size>.json (docs/design.md#model-contract).
The files are ~350 MB each: do not commit them.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import types
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

EMBED = 768
DEPTH = 12
FEATURE_BLOCKS = (2, 5, 8, 11)  # 0-based: blocks 3, 6, 9, 12
LORA_RANK = 4
HEAD_CHANNELS = 384
MEAN = [0.485, 0.456, 0.406]
STD = [0.229, 0.224, 0.225]


class ConvAct(nn.Module):
    """1x1 conv + ReLU; the conv is `.conv` so that state dict keys match mmcv's ConvModule."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.conv(x))


class AllMLPHead(nn.Module):
    def __init__(self, in_channels: int = 2 * EMBED, channels: int = HEAD_CHANNELS, levels: int = 4, upsample: int = 4):
        super().__init__()
        self.upsample = upsample
        self.convs = nn.ModuleList(ConvAct(in_channels, channels) for _ in range(levels))
        self.fusion_conv = ConvAct(channels * levels, channels)
        self.conv_seg = nn.Conv2d(channels, 1, 1)

    def forward(self, feats: list[tuple[torch.Tensor, torch.Tensor]], out_hw: tuple[int, int]) -> torch.Tensor:
        """feats: per level (patch tokens [B, C, h, w], class token [B, C]). The level's 1x1 conv sees
        [patches; class token broadcast over the map] (2C channels), computed without materialising
        the broadcast: conv(patches, W[:, :C]) + (W[:, C:] @ cls + b) (the same numbers; the graph
        has no Expand/Concat, which tract-onnx 0.23's optimiser fails on).

        The fusion conv runs on the patch grid, before the upsampling, and its ReLU after it:
        bilinear upsampling is linear, the same on every channel, with weights that sum to 1, so it
        commutes with a 1x1 conv and its bias — fuse(cat(up(y_i))) == up(fuse(cat(y_i))), the same
        function as SegFormer's order for 1/16 of the fusion's multiply-adds (at 224: 0.15 instead
        of 2.4 GMAC), one upsampling instead of four and no 4 x 384-channel map at 4x the grid."""
        h, w = feats[0][0].shape[2:]
        size = (h * self.upsample, w * self.upsample)
        levels = []
        for conv, (patches, cls) in zip(self.convs, feats):
            c = patches.shape[1]
            weight = conv.conv.weight[:, :, 0, 0]
            y = F.conv2d(patches, conv.conv.weight[:, :c]) + (cls @ weight[:, c:].T + conv.conv.bias)[:, :, None, None]
            levels.append(F.relu(y))
        fused = F.interpolate(self.fusion_conv.conv(torch.cat(levels, 1)), size=size, mode="bilinear", align_corners=False)
        x = self.conv_seg(F.relu(fused))
        return F.interpolate(x, size=out_hw, mode="bilinear", align_corners=False)


class RCMNet(nn.Module):
    def __init__(self, size: int):
        super().__init__()
        import timm

        if size % 14:
            sys.exit(f"--sizes: {size} is not a multiple of the patch size 14")
        self.size = size
        self.vit = timm.create_model("vit_base_patch14_dinov2", pretrained=False, img_size=size, num_classes=0)
        assert len(self.vit.blocks) == DEPTH and self.vit.num_prefix_tokens == 1
        self.head = AllMLPHead()

    def features(self, image: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        v = self.vit
        x = v.patch_embed(image)            # [B, N, C] (timm flattens)
        x = v._pos_embed(x)                 # class token + position embedding
        x = v.norm_pre(x)
        gh, gw = self.size // 14, self.size // 14
        out = []
        for i, blk in enumerate(v.blocks):
            x = blk(x)
            if i in FEATURE_BLOCKS:
                out.append((x[:, 1:].transpose(1, 2).reshape(x.shape[0], EMBED, gh, gw), x[:, 0]))
        return out

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(image), (self.size, self.size))


def load_state(path: Path) -> dict:
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    sd = torch.load(str(path), map_location="cpu", weights_only=True)
    for key in ("model", "state_dict"):
        if isinstance(sd, dict) and key in sd and isinstance(sd[key], dict):
            sd = sd[key]
    return sd


def load_dinov2(model: RCMNet, path: Path) -> None:
    from timm.models.vision_transformer import checkpoint_filter_fn

    sd = checkpoint_filter_fn(load_state(path), model.vit)
    missing, unexpected = model.vit.load_state_dict(sd, strict=False)
    missing = [k for k in missing if not k.startswith("head")]
    if missing or unexpected:
        sys.exit(f"--dinov2 {path}: missing keys {missing[:8]}, unexpected keys {unexpected[:8]}")


def lora_from_checkpoint(sd: dict) -> list[tuple[torch.Tensor, torch.Tensor]]:
    pairs = []
    for i in range(2 * DEPTH):
        a, b = sd.get(f"w_a_{i:03d}"), sd.get(f"w_b_{i:03d}")
        if a is None or b is None:
            sys.exit(f"--checkpoint: no w_a_{i:03d}/w_b_{i:03d} (expected {2 * DEPTH} LoRA pairs: q and v of {DEPTH} blocks)")
        if tuple(a.shape) != (a.shape[0], EMBED) or tuple(b.shape) != (EMBED, a.shape[0]):
            sys.exit(f"--checkpoint: w_a_{i:03d} {tuple(a.shape)} / w_b_{i:03d} {tuple(b.shape)} are not [r, {EMBED}] / [{EMBED}, r]")
        pairs.append((a.float(), b.float()))
    return pairs


@torch.no_grad()
def merge_lora(model: RCMNet, pairs: list[tuple[torch.Tensor, torch.Tensor]]) -> None:
    """qkv(x) + [B_q A_q x, 0, B_v A_v x] == (W + [B_q A_q; 0; B_v A_v]) x."""
    for i, blk in enumerate(model.vit.blocks):
        w = blk.attn.qkv.weight  # [3C, C]: q rows, k rows, v rows
        (aq, bq), (av, bv) = pairs[2 * i], pairs[2 * i + 1]
        w[:EMBED] += bq @ aq
        w[2 * EMBED:] += bv @ av


def prescaled_attention(self, x: torch.Tensor, attn_mask=None, is_causal: bool = False) -> torch.Tensor:
    """timm's `Attention.forward` (its unfused path) for q rows already scaled by 1/sqrt(head dim)
    (`fold_for_inference`): softmax(q k^T) v, projected."""
    assert attn_mask is None and not is_causal
    b, n, _ = x.shape
    q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, self.head_dim).permute(2, 0, 3, 1, 4).unbind(0)
    x = ((q @ k.transpose(-2, -1)).softmax(dim=-1) @ v).transpose(1, 2).reshape(b, n, self.attn_dim)
    return self.proj(x)


@torch.no_grad()
def fold_for_inference(model: RCMNet) -> None:
    """Folds the blocks' constant scalings into the linear layers before them, for the exported
    graph: the attention's 1/sqrt(head dim) (1/8: a power of two) into the q rows of qkv, and
    DINOv2's LayerScale gammas into the attention's output projection and the MLP's fc2
    (g * (W x + b) == (diag(g) W) x + g * b). The same function without 48 elementwise
    multiplications (4 a block; in the int8 graph each one sits between dequantised tensors)."""
    for blk in model.vit.blocks:
        a = blk.attn
        assert isinstance(a.q_norm, nn.Identity) and isinstance(a.k_norm, nn.Identity)
        assert isinstance(a.norm, nn.Identity) and a.gate is None
        a.qkv.weight[: a.attn_dim] *= a.scale
        if a.qkv.bias is not None:
            a.qkv.bias[: a.attn_dim] *= a.scale
        a.forward = types.MethodType(prescaled_attention, a)
        for name, linear in (("ls1", a.proj), ("ls2", blk.mlp.fc2)):
            gamma = getattr(blk, name).gamma
            linear.weight *= gamma[:, None]
            linear.bias *= gamma
            setattr(blk, name, nn.Identity())


def random_lora(gen: torch.Generator, r: int = LORA_RANK, b_std: float = 0.0) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """As RCMNet initialises LoRA: A kaiming-uniform (a = sqrt(5): U(-1/sqrt(C), 1/sqrt(C))), B zero."""
    bound = 1.0 / EMBED ** 0.5
    return [((torch.rand(r, EMBED, generator=gen) * 2 - 1) * bound, torch.randn(EMBED, r, generator=gen) * b_std)
            for _ in range(2 * DEPTH)]


@torch.no_grad()
def self_test(size: int) -> None:
    """The merged graph equals the unmerged LoRA forward (non-zero B), on a small random input."""
    torch.manual_seed(1)
    m = RCMNet(size).eval()
    pairs = random_lora(torch.Generator().manual_seed(2), b_std=0.05)
    x = torch.randn(1, 3, size, size)
    originals = [blk.attn.qkv for blk in m.vit.blocks]

    class LoRAqkv(nn.Module):
        def __init__(self, qkv, q, v):
            super().__init__()
            self.qkv, self.q, self.v = qkv, q, v

        def forward(self, t):
            out = self.qkv(t)
            dq = t @ self.q[0].T @ self.q[1].T
            dv = t @ self.v[0].T @ self.v[1].T
            return torch.cat([out[..., :EMBED] + dq, out[..., EMBED:2 * EMBED], out[..., 2 * EMBED:] + dv], -1)

    for i, blk in enumerate(m.vit.blocks):
        blk.attn.qkv = LoRAqkv(originals[i], pairs[2 * i], pairs[2 * i + 1])
    ref = m(x)
    for i, blk in enumerate(m.vit.blocks):
        blk.attn.qkv = originals[i]
    merge_lora(m, pairs)
    got = m(x)
    err = (got - ref).abs().max().item() / max(ref.abs().max().item(), 1e-6)
    print(f"self-test: merged LoRA vs unmerged forward at {size}: max relative difference {err:.2e}")
    if err > 1e-4:
        sys.exit("self-test failed")

    # the inference folds against timm's own forward, on weights that make both matter: LayerScale
    # gammas far from their 1e-5 init, q and k large enough for a peaked attention
    f = RCMNet(size).eval()
    gen = torch.Generator().manual_seed(3)
    for blk in f.vit.blocks:
        blk.attn.qkv.weight.normal_(0, 0.08, generator=gen)
        blk.ls1.gamma.uniform_(0.5, 1.5, generator=gen)
        blk.ls2.gamma.uniform_(0.5, 1.5, generator=gen)
    ref = f(x)
    fold_for_inference(f)
    got = f(x)
    err = (got - ref).abs().max().item() / max(ref.abs().max().item(), 1e-6)
    print(f"self-test: attention scale and LayerScale folded vs timm's forward: max relative difference {err:.2e}")
    if err > 1e-4:
        sys.exit("self-test failed")

    # the head's split 1x1 conv vs the plain one on [patches; broadcast class token]
    head = m.head
    for p in head.parameters():
        p.normal_(0, 0.05)
    feats = [(torch.randn(1, EMBED, 5, 5), torch.randn(1, EMBED)) for _ in range(4)]
    got = head(feats, (70, 70))
    ups = []
    for conv, (patches, cls) in zip(head.convs, feats):
        full = torch.cat([patches, cls[:, :, None, None].expand(-1, -1, 5, 5)], 1)
        ups.append(F.interpolate(conv(full), size=(20, 20), mode="bilinear", align_corners=False))
    ref = F.interpolate(head.conv_seg(head.fusion_conv(torch.cat(ups, 1))), size=(70, 70), mode="bilinear", align_corners=False)
    err = (got - ref).abs().max().item() / max(ref.abs().max().item(), 1e-6)
    print(f"self-test: head (split class-token conv, fusion before the upsampling) vs SegFormer's order: max relative difference {err:.2e}")
    if err > 1e-4:
        sys.exit("self-test failed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out-dir", type=Path, required=True, help="writes rcmnet_<size>.onnx and rcmnet_<size>.json here")
    ap.add_argument("--sizes", type=int, nargs="+", default=[224, 532], help="input sizes (multiples of 14)")
    ap.add_argument("--dinov2", type=Path, help="DINOv2 ViT-B/14 weights (.pth from the DINOv2 release, or timm .pth/.safetensors)")
    ap.add_argument("--checkpoint", type=Path, help="an RCMNet checkpoint: w_a_###/w_b_### LoRA keys + the head's state dict")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random weights")
    ap.add_argument("--opset", type=int, default=20,
                    help="ONNX opset; 20 has GELU as one operator (ONNX Runtime and tract run it as one kernel; below 20 it is five)")
    ap.add_argument("--no-verify", action="store_true", help="skip the onnxruntime run that compares with PyTorch")
    ap.add_argument("--self-test", action="store_true", help="check the LoRA merge first (at 224)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    if args.self_test:
        self_test(224)
    ckpt = load_state(args.checkpoint) if args.checkpoint else None
    if ckpt is not None and args.dinov2 is None:
        warnings.warn("--checkpoint without --dinov2: the LoRA and head are trained, the backbone is random")
    args.out_dir.mkdir(parents=True, exist_ok=True)

    for size in args.sizes:
        t0 = time.time()
        torch.manual_seed(args.seed)
        model = RCMNet(size)
        if args.dinov2:
            load_dinov2(model, args.dinov2)
        if ckpt is not None:
            merge_lora(model, lora_from_checkpoint(ckpt))
            head_sd = {k: v for k, v in ckpt.items() if not k.startswith(("w_a_", "w_b_"))}
            missing, unexpected = model.head.load_state_dict(head_sd, strict=False)
            if missing:
                sys.exit(f"--checkpoint: the head's {missing[:8]} are missing (has {sorted(head_sd)[:8]} ...)")
            if unexpected:
                print(f"--checkpoint: ignoring keys {unexpected[:8]}")
        else:
            merge_lora(model, random_lora(torch.Generator().manual_seed(args.seed)))  # B = 0: a no-op, as at init
        model.eval()
        fold_for_inference(model)

        onnx_path = args.out_dir / f"rcmnet_{size}.onnx"
        x = torch.randn(1, 3, size, size, generator=torch.Generator().manual_seed(args.seed))
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.onnx.export(model, (x,), str(onnx_path), dynamo=False, opset_version=args.opset,
                              input_names=["image"], output_names=["confidence"], do_constant_folding=True)
        t_export = time.time() - t0
        import onnx

        onnx.checker.check_model(str(onnx_path))
        weights = "random (seed %d)" % args.seed if args.dinov2 is None and ckpt is None else \
            f"dinov2={args.dinov2.name if args.dinov2 else 'random'}; checkpoint={args.checkpoint.name if args.checkpoint else 'none'}"
        card = {
            "name": f"rcmnet-dinov2-vitb14-lora4-allmlp-{size}", "version": "1", "task": "confidence",
            "input": "image", "output": "confidence", "height": size, "width": size,
            "normalization": {"scale": 1.0 / 255.0, "mean": MEAN, "std": STD}, "scale": 255,
            "trained_on": weights,
        }
        (args.out_dir / f"rcmnet_{size}.json").write_text(json.dumps(card, indent=2) + "\n")
        mb = onnx_path.stat().st_size / 1e6
        msg = f"rcmnet {size}: {onnx_path} {mb:.1f} MB, exported in {t_export:.1f} s, weights {weights}"
        if not args.no_verify:
            import onnxruntime as ort

            with torch.no_grad():
                t1 = time.time()
                ref = model(x).numpy()
                t_torch = time.time() - t1
            so = ort.SessionOptions()
            so.intra_op_num_threads = args.threads
            sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
            sess.run(None, {"image": x.numpy()})
            t1 = time.time()
            got = sess.run(None, {"image": x.numpy()})[0]
            t_ort = time.time() - t1
            assert got.shape == (1, 1, size, size), got.shape
            diff = float(np.abs(got - ref).max())
            msg += (f"; output {list(got.shape)}, onnxruntime vs PyTorch max abs diff {diff:.2e} "
                    f"(output range {ref.min():.3g}..{ref.max():.3g}); one forward: PyTorch {t_torch:.2f} s, "
                    f"onnxruntime {t_ort:.2f} s ({args.threads} threads)")
        print(msg, flush=True)


if __name__ == "__main__":
    main()
