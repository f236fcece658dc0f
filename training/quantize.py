#!/usr/bin/env python3
"""Static int8 quantisation of an esd-replay model with ONNX Runtime's tooling (issue 15).

The calibration inputs are exactly what the models see in a replay: the `.npy` tensors that
`esd-replay eval REC --dump-inputs DIR` writes (DIR/confidence/*.npy for a confidence model,
DIR/trajectory/*.npy, context frames included, for a trajectory model). The model's card says
which; the folder for that task is used.

The output is in QDQ form (QuantizeLinear/DequantizeLinear pairs around int8 weights and
activations, standard ONNX operators only), so the embedded tract backend can run it as well as
ONNX Runtime (whose `com.microsoft` QGemm/QLinear* operators of the QOperator form tract lacks).
Weights per channel, activations per tensor, both signed int8 (S8S8, what ONNX Runtime's VNNI/AMX
kernels take on x86).

The card is written beside the model (`MODEL_int8.json`), the same as the float one with
`quantized` saying how and from which calibration set.

Usage:
    python training/quantize.py models/confidence.onnx --calibrate DIR -o OUT/confidence_int8.onnx
        [--max-inputs 64] [--method minmax|entropy|percentile] [--no-preprocess]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx
from onnxruntime.quantization import (
    CalibrationDataReader,
    CalibrationMethod,
    QuantFormat,
    QuantType,
    quantize_static,
)
from onnxruntime.quantization.shape_inference import quant_pre_process


class NpyReader(CalibrationDataReader):
    """Feeds the dumped input tensors, one per call, under the graph's input name."""

    def __init__(self, files: list[Path], input_name: str):
        self.files = list(files)
        self.input_name = input_name
        self.index = 0

    def get_next(self):
        if self.index >= len(self.files):
            return None
        tensor = np.load(self.files[self.index]).astype(np.float32)
        self.index += 1
        return {self.input_name: tensor}

    def rewind(self):
        self.index = 0


def calibration_files(folder: Path, limit: int) -> list[Path]:
    """Up to `limit` files evenly spread over the sorted dump (frames across the recording)."""
    files = sorted(folder.glob("*.npy"))
    if not files:
        sys.exit(f"{folder}: no .npy inputs (esd-replay eval REC --dump-inputs DIR writes them)")
    if len(files) <= limit:
        return files
    picks = np.linspace(0, len(files) - 1, limit).round().astype(int)
    return [files[i] for i in sorted(set(picks.tolist()))]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", type=Path, help="the float32 model (its card NAME.json beside it)")
    p.add_argument("--calibrate", type=Path, required=True, help="the folder of `eval --dump-inputs`")
    p.add_argument("-o", "--output", type=Path, required=True, help="the int8 model to write")
    p.add_argument("--max-inputs", type=int, default=64, help="calibration inputs used (spread evenly)")
    p.add_argument(
        "--method",
        choices=["minmax", "entropy", "percentile"],
        default="minmax",
        help="activation range calibration",
    )
    p.add_argument("--no-preprocess", action="store_true", help="skip ONNX Runtime's shape inference + optimisation pass")
    args = p.parse_args()

    card_path = args.model.with_suffix(".json")
    card = json.loads(card_path.read_text())
    task = card["task"]
    if task not in ("confidence", "trajectory"):
        sys.exit(f"{card_path}: unknown task {task!r}")
    folder = args.calibrate / task
    files = calibration_files(folder, args.max_inputs)

    model = onnx.load(str(args.model))
    input_name = model.graph.input[0].name
    args.output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        source = args.model
        if not args.no_preprocess:
            source = Path(tmp) / "preprocessed.onnx"
            quant_pre_process(str(args.model), str(source), skip_symbolic_shape=True)
        method = {
            "minmax": CalibrationMethod.MinMax,
            "entropy": CalibrationMethod.Entropy,
            "percentile": CalibrationMethod.Percentile,
        }[args.method]
        quantize_static(
            str(source),
            str(args.output),
            NpyReader(files, input_name),
            quant_format=QuantFormat.QDQ,
            activation_type=QuantType.QInt8,
            weight_type=QuantType.QInt8,
            per_channel=True,
            calibrate_method=method,
            op_types_to_quantize=["Conv", "MatMul", "Gemm"],
            extra_options={"ActivationSymmetric": False, "WeightSymmetric": True},
        )
    onnx.checker.check_model(str(args.output))

    card["name"] = f"{card['name']}-int8"
    card["quantized"] = {
        "format": "QDQ, static int8 (weights per channel S8, activations per tensor S8)",
        "tool": "onnxruntime.quantization.quantize_static",
        "ops": ["Conv", "MatMul", "Gemm"],
        "calibration": {
            "method": args.method,
            "inputs": len(files),
            "from": str(folder),
            "first": files[0].name,
            "last": files[-1].name,
        },
        "float_model": args.model.name,
    }
    out_card = args.output.with_suffix(".json")
    out_card.write_text(json.dumps(card, indent=2) + "\n")
    print(f"wrote {args.output} ({args.output.stat().st_size / 1e6:.1f} MB) and {out_card}: "
          f"{len(files)} calibration inputs from {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
