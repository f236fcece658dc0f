"""Recomputes esd-replay's A/B statistics with the reference tools: for each case of the input
JSON (`clips`: [{sum, frames}], `indices`: the resamples' clip indices, `level`, and esd-replay's
`interval` and `wilcoxon`), numpy's percentiles of the frame-weighted means of the same resamples
and `scipy.stats.wilcoxon` of the clips' mean deltas (zero_method="wilcox", the same method, no
continuity correction). Prints one JSON object per case: the reference values; exits 1 when any
differs from esd-replay's beyond 1e-9."""

import json
import sys

import numpy as np
from scipy import stats

TOL = 1e-9


def main():
    cases = json.load(open(sys.argv[1]))
    failures, out = [], []
    for k, case in enumerate(cases):
        sums = np.array([c["sum"] for c in case["clips"]], dtype=float)
        frames = np.array([c["frames"] for c in case["clips"]], dtype=float)
        idx = np.array(case["indices"], dtype=int)
        means = sums[idx].sum(axis=1) / frames[idx].sum(axis=1)
        tail = (1.0 - case["level"]) / 2.0 * 100.0
        low, high = np.percentile(means, [tail, 100.0 - tail])
        ref = {"case": k, "interval": {"low": low, "high": high}}
        ours = case["interval"]
        if abs(ours["low"] - low) > TOL or abs(ours["high"] - high) > TOL:
            failures.append(f"case {k}: interval {ours} != numpy [{low}, {high}]")
        d = sums / frames
        w = case["wilcoxon"]
        if w is None:
            if np.any(d != 0):
                failures.append(f"case {k}: no Wilcoxon test, but non-zero deltas {d}")
        else:
            res = stats.wilcoxon(d, zero_method="wilcox", correction=False, method=w["method"])
            ref["wilcoxon"] = {"statistic": float(res.statistic), "p_value": float(res.pvalue)}
            if abs(res.statistic - w["statistic"]) > TOL or abs(res.pvalue - w["p_value"]) > TOL:
                failures.append(f"case {k} ({w['method']}): ours {w}, scipy {ref['wilcoxon']}")
        out.append(ref)
    print(json.dumps(out))
    if failures:
        print("\n".join(failures), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
