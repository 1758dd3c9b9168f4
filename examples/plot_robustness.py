"""Figures of README's "Robustness" section from the CSVs of examples/fig12.toml and
examples/drift.toml (until `gyroscan plot` exists, issue 6).

    gyroscan scan --grid examples/fig12.toml --out fig12.csv
    gyroscan scan --grid examples/drift.toml --out drift.csv
    python3 examples/plot_robustness.py fig12.csv drift.csv   # writes examples/fig12.png, drift.png

Needs matplotlib. Error bars are one standard error of the mean over the realizations.
"""
import csv
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def fig12(path):
    r = rows(path)
    reps = int(r[0]["realizations_ok"])
    sizes = sorted({int(x["n"]) for x in r})
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for n in [2, 3, 4, 8, 12, 16]:
        pts = sorted((float(x["lambda"]), float(x["sense_amplitude"]), float(x["sense_amplitude_std"]))
                     for x in r if int(x["n"]) == n)
        lam = [p[0] for p in pts]
        amp = [p[1] * 1e3 for p in pts]
        se = [p[2] * 1e3 / math.sqrt(reps) for p in pts]
        left.errorbar(lam, amp, yerr=se, marker="o", ms=3, capsize=2, label=f"N = {n}")
    left.set_xlabel("coupling λ (N/m)")
    left.set_ylabel("sense amplitude |Σ y_j| / N (mm)")
    left.set_title(f"mean over {reps} mass draws (±10 %), A_d = 1e-3 N, Ω_z = 100 rad/s")
    left.legend(fontsize=8)
    for lam in ["-0.65", "-0.5", "0"]:
        pts = sorted((int(x["n"]), float(x["sense_amplitude"]), float(x["sense_amplitude_std"]))
                     for x in r if float(x["lambda"]) == float(lam))
        right.errorbar([p[0] for p in pts], [p[1] * 1e3 for p in pts],
                       yerr=[p[2] * 1e3 / math.sqrt(reps) for p in pts],
                       marker="o", ms=3, capsize=2, label=f"λ = {lam}" + (" (uncoupled)" if lam == "0" else ""))
    right.set_xlabel("ring size N")
    right.set_ylabel("sense amplitude |Σ y_j| / N (mm)")
    right.set_xticks(sizes)
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "fig12.png", dpi=110)


def drift(path):
    r = sorted(rows(path), key=lambda x: int(x["n"]))
    n = [int(x["n"]) for x in r]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    left.plot(n, [float(x["phase_drift"]) for x in r], "o-", label="coupled, λ = -0.65")
    left.plot(n, [float(x["phase_drift_uncoupled"]) for x in r], "s--", label="uncoupled, λ = 0")
    left.axhline(math.pi / math.sqrt(3), color="grey", lw=0.8, ls=":")
    left.text(n[0], math.pi / math.sqrt(3) - 0.04, "uniformly random phases (π/√3)", fontsize=7)
    left.set_xlabel("ring size N")
    left.set_ylabel("phase drift of Σ y_j (rad)")
    left.set_xticks(n)
    left.legend(fontsize=8)
    right.plot(n, [float(x["phase_drift_ratio"]) for x in r], "o-", label="phase_drift_ratio")
    right.plot(n, [float(x["phase_jitter_ratio"]) for x in r], "^--", label="phase_jitter_ratio (noise only)")
    right.axhline(1.0, color="grey", lw=0.8)
    right.set_xlabel("ring size N")
    right.set_ylabel("coupled / uncoupled")
    right.legend(fontsize=8)
    right.set_xticks(n)
    right.set_title(f"{r[0]['realizations_ok']} realizations × windows, masses ±10 %, noise")
    fig.tight_layout()
    fig.savefig(HERE / "drift.png", dpi=110)


if __name__ == "__main__":
    fig12(sys.argv[1])
    drift(sys.argv[2])
