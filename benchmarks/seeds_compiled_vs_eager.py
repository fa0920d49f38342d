"""Does the compiled update step learn what the eager one learns? A comparison over training seeds.

Compilation changes floating-point rounding, so one seed's run differs between the two paths;
the question is one over seeds. This reads each stage's per-seed scores of a seed study
(``data/seeds/<stage>/seed_<k>/evaluation.json``, written by ``dvc repro studies/dvc.yaml``)
and compares them with reference scores of the same study on another path
(``benchmarks/reference/seeds_eager.json``: the eager path), stage by stage: both IQMs with their
95% intervals and P(new > reference) with its interval. An interval of P that contains 0.5
means the two paths cannot be told apart with these seeds.

    python benchmarks/seeds_compiled_vs_eager.py --seeds data/seeds [--reference FILE] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from flock.stats import compare_runs, summarize

STAGES = {
    "bc": "behaviour cloning",
    "offline": "offline Double DQN",
    "online": "online fine-tuning",
    "online_scratch": "the paper's from-scratch run",
    "cbc": "continuous BC",
    "td3bc": "TD3+BC",
    "td3": "TD3 fine-tuning",
}


def seed_scores(folder: Path) -> list[float]:
    """The normalized scores of ``folder/seed_<k>/evaluation.json``, in seed order."""
    files = sorted(folder.glob("seed_*/evaluation.json"), key=lambda p: int(p.parent.name.split("_")[1]))
    return [json.loads(p.read_text())["normalized_score"] for p in files]


def compiled_flags(folder: Path) -> set[bool]:
    """Whether each seed's run compiled its update step (its ``timing.json``)."""
    return {
        bool(json.loads(p.read_text()).get("compiled", False)) for p in folder.glob("seed_*/timing.json")
    }


def table(seeds: Path, reference: dict[str, list[float]]) -> str:
    rows = [
        "| stage | update step | seeds | reference IQM [95% CI] | this run IQM [95% CI] | P(this > reference) [95% CI] | verdict |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for key, name in STAGES.items():
        new = seed_scores(seeds / key)
        ref = reference.get(key)
        if not new or not ref:
            continue
        a, b = summarize(new), summarize(ref)
        c = compare_runs(new, ref)
        flags = compiled_flags(seeds / key)
        step = "compiled" if flags == {True} else "eager" if flags == {False} else "mixed"
        verdict = "noise (contains 0.5)" if not c["significant"] else "a real difference"
        rows.append(
            f"| {name} | {step} | {len(new)} vs {len(ref)} | {b['iqm']:.3f} [{b['ci_low']:.3f}, {b['ci_high']:.3f}] "
            f"| {a['iqm']:.3f} [{a['ci_low']:.3f}, {a['ci_high']:.3f}] "
            f"| {c['poi']:.2f} [{c['ci_low']:.2f}, {c['ci_high']:.2f}] | {verdict} |"
        )
    return "\n".join(rows) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=Path, default=Path("data/seeds"), help="the seed study's output folder")
    ap.add_argument(
        "--reference",
        type=Path,
        default=Path(__file__).parent / "reference" / "seeds_eager.json",
        help="per-seed reference scores, {stage: [score, ...]}",
    )
    ap.add_argument("--out", type=Path, help="also write the table here")
    args = ap.parse_args()
    if not args.seeds.is_dir():
        print(f"{args.seeds}: no seed study here (dvc repro studies/dvc.yaml:seeds_report)", file=sys.stderr)
        return 1
    reference = {k: v for k, v in json.loads(args.reference.read_text()).items() if k in STAGES}
    text = table(args.seeds, reference)
    print(text, end="")
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
