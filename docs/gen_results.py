"""Write the results pages' tables and figures from the pipeline's outputs, never by hand.

    python docs/gen_results.py                        # after `dvc repro`: the main job's report
    python docs/gen_results.py --seeds data/seeds/report   # after the seed study (flock aggregate)
    python docs/gen_results.py --check                # exit 1 where a page differs from the outputs

The main job's block of ``docs/results.md`` is :func:`flock.pipeline.plots.report_tables` of
``data/report/report.json``: the same function writes ``data/report/report.md``, so the page and
the report agree value for value. The seed study's block (in ``docs/results.md`` and
``README.md``) is written from ``aggregate.json``. Each block sits between
``<!-- begin generated: NAME ... -->`` and ``<!-- end generated: NAME -->``; the figures are copied
beside the pages.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: The seed study's groups, in table order, as the results pages name them.
SEED_LABELS = {
    "bc": "behaviour cloning",
    "offline": "offline Double DQN, all nine actions backed up",
    "online": "online fine-tuning (from offline)",
    "online_scratch": "online Double DQN from scratch (the paper's run)",
    "cbc": "continuous BC (regression on a\\*_c)",
    "td3bc": "TD3+BC (seed k from continuous BC seed k)",
    "td3": "TD3 fine-tuning (a policy set with margin 0.3, seed k from TD3+BC seed k)",
}
#: The comparisons of the seed study, as the results pages name them.
PAIR_LABELS = {
    ("online", "offline"): "fine-tuning > offline",
    ("offline", "bc"): "offline > behaviour cloning",
    ("online", "online_scratch"): "fine-tuning > the paper's from-scratch run",
    ("td3bc", "cbc"): "TD3+BC > continuous BC",
    ("td3", "td3bc"): "TD3 fine-tuning > TD3+BC",
}
#: Short names of the groups, for the verdicts.
SHORT = {
    "bc": "BC",
    "offline": "offline",
    "online": "fine-tuning",
    "online_scratch": "the from-scratch run",
    "cbc": "continuous BC",
    "td3bc": "TD3+BC",
    "td3": "TD3 fine-tuning",
}
#: Figures copied beside the pages: (output folder's file, page file).
MAIN_FIGURES = (
    ("learning_curves.png", "learning_curves.png"), ("continuous_curves.png", "continuous_curves.png"),
    ("frame_strip.png", "frame_strip.png"),
)
SEED_FIGURES = (("learning_curves.png", "seeds_learning_curves.png"), ("scores.png", "seeds_scores.png"))


class GenerateError(Exception):
    """An output is missing or a page has no place for a block."""


def _num(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _interval(low: float | None, high: float | None, digits: int = 3) -> str:
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return "n/a"
    return f"[{low:.{digits}f}, {high:.{digits}f}]"


def _read(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise GenerateError(f"{path}: not readable ({exc.__class__.__name__})") from None


def main_block(report: Path) -> str:
    """The main job's tables, from ``report/report.json`` (written by ``flock report``)."""
    sys.path.insert(0, str(ROOT))
    from flock.pipeline.plots import report_tables

    data = _read(report / "report.json")
    ev = data["evaluation"]
    head = (
        f"Evaluation: {ev['episodes']} episodes of {ev['episode_steps']} steps on fixed worlds "
        f"(seeds {ev['first_seed']}..{ev['last_seed']}); one training seed per row"
        + (f"; made on {data['machine']}." if data.get("machine") else ".")
    )
    return head + "\n\n" + report_tables(data).rstrip("\n")


def seeds_block(folder: Path) -> str:
    """The table over seeds and the comparisons, from ``folder/aggregate.json`` (``flock aggregate``)."""
    agg = _read(folder / "aggregate.json")
    groups = agg["groups"]
    lines = [
        "| policy | seeds | IQM | 95% CI | mean | each seed (0, 1, ...) |",
        "|---|---:|---:|---:|---:|---|",
        "| random | | 0.000 | | | |",
        "| Reynolds expert a* | | 1.000 | | | |",
    ]
    order = [g for g in SEED_LABELS if g in groups] + [g for g in groups if g not in SEED_LABELS]
    for g in order:
        entry, s = groups[g], groups[g]["summary"]
        seeds = ", ".join(_num(v) for v in entry["scores"])
        lines.append(
            f"| {SEED_LABELS.get(g, entry['label'])} | {entry['n_seeds']} | {_num(s['iqm'])} "
            f"| {_interval(s['ci_low'], s['ci_high'])} | {_num(s['mean'])} | {seeds} |"
        )
    lines += ["", "| comparison | P(X > Y) | 95% CI | verdict |", "|---|---:|---:|---|"]
    for c in agg["comparisons"]:
        name = PAIR_LABELS.get((c["x"], c["y"]), f"{c['x']} > {c['y']}")
        verdict = c["verdict"]
        if c.get("better") == c["y"]:
            verdict += f": {SHORT.get(c['y'], c['y'])} scores higher"
        lines.append(
            f"| {name} | {_num(c['poi'], 2)} | {_interval(c['ci_low'], c['ci_high'], 2)} | {verdict} |"
        )
    return "\n".join(lines)


def replace_block(text: str, name: str, content: str) -> str:
    """``text`` with the block ``name`` holding ``content`` (its begin and end markers kept)."""
    pattern = re.compile(
        rf"(<!-- begin generated: {re.escape(name)}\b[^>]*-->\n)(.*?)(\n<!-- end generated: {re.escape(name)} -->)",
        re.DOTALL,
    )
    if not pattern.search(text):
        raise GenerateError(f"no block '{name}' (<!-- begin generated: {name} ... -->) in the page")
    return pattern.sub(lambda m: m.group(1) + content + m.group(3), text, count=1)


def pages_for(main: Path | None, seeds: Path | None, root: Path = ROOT) -> dict[Path, str]:
    """Every page this run rewrites, with its new text."""
    pages = {root / "docs" / "results.md": None, root / "README.md": None}
    texts = {p: p.read_text() for p in pages}
    results = root / "docs" / "results.md"
    if main is not None:
        texts[results] = replace_block(texts[results], "main job", main_block(main))
    if seeds is not None:
        block = seeds_block(seeds)
        for page in texts:
            texts[page] = replace_block(texts[page], "seeds", block)
    return texts


def run(main: Path | None, seeds: Path | None, check: bool, root: Path = ROOT) -> list[str]:
    """Write (or with ``check``, compare) the pages and figures; returns the pages that differ."""
    differ = []
    for page, text in pages_for(main, seeds, root).items():
        if page.read_text() != text:
            differ.append(str(page.relative_to(root)))
            if not check:
                tmp = page.with_name(page.name + ".tmp")
                tmp.write_text(text)
                tmp.replace(page)
    if not check:
        for folder, figures in ((main, MAIN_FIGURES), (seeds, SEED_FIGURES)):
            for source, target in figures if folder is not None else ():
                if (folder / source).is_file():
                    shutil.copyfile(folder / source, root / "docs" / target)
    return differ


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--main", type=Path, help="the main job's report folder (default: data/report if present)"
    )
    parser.add_argument("--seeds", type=Path, help="the seed study's aggregate folder (data/seeds/report)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page differs")
    args = parser.parse_args(argv)
    main_dir = args.main
    if main_dir is None and args.seeds is None and (ROOT / "data" / "report" / "report.json").is_file():
        main_dir = ROOT / "data" / "report"
    if main_dir is None and args.seeds is None:
        print(
            "gen_results: no outputs given and no data/report/report.json (run dvc repro first)",
            file=sys.stderr,
        )
        return 1
    try:
        differ = run(main_dir, args.seeds, args.check)
    except GenerateError as exc:
        print(f"gen_results: {exc}", file=sys.stderr)
        return 1
    what = "differ from the outputs" if args.check else "rewritten"
    print(f"gen_results: {', '.join(differ) or 'no page'} {what}")
    return 1 if args.check and differ else 0


if __name__ == "__main__":
    sys.exit(main())
