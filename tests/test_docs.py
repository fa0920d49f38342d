"""The docs: words about how flock was made stay out, citations point at real rules, the quick
profile keeps up with the pipeline, and the README stays short."""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from support.paths import FIXTURES, ROOT

#: Phrases about the development process, not about what flock does for a user.
PROCESS_WORDS = {
    "a numbered stretch of work": re.compile(r"\bsession\s+\d+", re.IGNORECASE),
    "an issue number": re.compile(r"\bissue\s+#?\d+", re.IGNORECASE),
    '"the issue"': re.compile(r"\bthe\s+issue\b", re.IGNORECASE),
    "a SPEC number (cite docs/spec.md, section N)": re.compile(r"\bSPEC\s+(sections?\s+)?\d+", re.IGNORECASE),
    '"on this machine" (name the machine)': re.compile(r"\bon\s+this\s+machine\b", re.IGNORECASE),
    "a commit hash as evidence": re.compile(r"\bfresh\s+clone\s+of\s+`?[0-9a-f]{7,40}\b", re.IGNORECASE),
}
#: What the check reads: the README, the docs, the package and the benchmarks, and the pipelines'
#: settings and stage descriptions (which `dvc` shows).
CHECKED = ("README.md", "docs", "flock", "benchmarks", "params.yaml", "dvc.yaml", "studies")
TEXT_SUFFIXES = {".md", ".py", ".yml", ".yaml", ".txt"}


def process_words(paths: list[Path]) -> list[str]:
    """Every hit of :data:`PROCESS_WORDS` in the text files under ``paths``, as ``path:line: what``."""
    hits = []
    for top in paths:
        files = sorted(top.rglob("*")) if top.is_dir() else [top]
        for path in files:
            if not path.is_file() or path.suffix not in TEXT_SUFFIXES or "__pycache__" in path.parts:
                continue
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                for what, pattern in PROCESS_WORDS.items():
                    for m in pattern.finditer(line):
                        rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                        hits.append(f"{rel}:{number}: {what}: {m.group(0)!r}")
    return hits


def test_no_process_words_in_the_readme_docs_code_and_benchmarks() -> None:
    tests = [p for p in sorted((ROOT / "tests").rglob("*.py")) if p.name != Path(__file__).name]  # this file plants them
    hits = process_words([ROOT / p for p in CHECKED] + tests)
    assert not hits, "words about how flock was developed:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "planted",
    [
        "the figures of session 9",
        "as issue 12 asks",
        "Targets of the issue, below",
        "the continuous expert (SPEC 7)",
        "see SPEC section 10",
        "measured on this machine",
        "a fresh clone of `4e06197`",
    ],
)
def test_the_check_finds_a_planted_process_word(tmp_path: Path, planted: str) -> None:
    clean = tmp_path / "clean.py"
    clean.write_text('"""The continuous expert (docs/spec.md, section 7), on a 2-core AMD EPYC."""\n')
    assert process_words([tmp_path]) == []
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "page.md").write_text(f"# A page\n\nSome text, {planted}, more text.\n")
    hits = process_words([tmp_path])
    assert len(hits) == 1 and "page.md:3:" in hits[0], hits


def spec_sections() -> set[int]:
    text = (ROOT / "docs" / "spec.md").read_text()
    return {int(n) for n in re.findall(r"^## (\d+)\. ", text, re.MULTILINE)}


def test_docs_spec_has_the_numbered_sections_the_code_cites() -> None:
    sections = spec_sections()
    assert sections == set(range(1, 13))
    cited: dict[int, list[str]] = {}
    cite = re.compile(r"docs/spec\.md,\s+sections?\s+(\d+)(?:\s*(?:-|and)\s*(\d+))?")
    for top in ("flock", "benchmarks", "docs"):
        for path in (ROOT / top).rglob("*.py"):
            for m in cite.finditer(path.read_text()):
                first, last = int(m.group(1)), int(m.group(2) or m.group(1))
                for n in range(first, last + 1):
                    cited.setdefault(n, []).append(str(path.relative_to(ROOT)))
    assert cited, "no citation of docs/spec.md found: the pattern is wrong"
    missing = {n: paths for n, paths in cited.items() if n not in sections}
    assert not missing, f"citations of sections docs/spec.md does not have: {missing}"


def test_readme_is_short_and_keeps_the_commands_ci_reads() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    ci = (ROOT / ".ci" / "run").read_text()
    for marker in ("<!-- main-command -->", "<!-- test-command -->"):
        assert marker in text
    test_command = fenced_block(text, "<!-- test-command -->")
    assert "docs" in re.search(r'-e "\.\[([^\]]*)\]"', test_command).group(1).split(",")
    assert "mkdocs build --strict" in ci
    assert "dvc repro" in fenced_block(text, "<!-- main-command -->")


def fenced_block(text: str, marker: str) -> str:
    """The first fenced code block after ``marker`` (as .ci/run reads the README's commands)."""
    after = text.split(marker, 1)[1]
    m = re.search(r"```[a-z]*\n(.*?)\n```", after, re.DOTALL)
    assert m, f"no code block after {marker}"
    return m.group(1)


# --- the quick profile ------------------------------------------------------------------------------

#: A setting is a budget when its name says it counts work: steps, episodes, epochs, or how often
#: something runs. These are not, and stay out of the profile:
NOT_BUDGETS = {
    "td3.finetune_random_steps": "0 already: fine-tuning takes no random steps",
    "env.episode_steps": "the episode length is part of the task (docs/spec.md, section 2), not a budget",
    "generate.shard_episodes": "how episodes are split into files, not how many there are",
    "ddqn.eval_episodes": "0 already: from scratch the driver's online.eval_episodes, which the profile sets",
}
BUDGET_NAME = re.compile(r"(steps|episodes|epochs|_every|warmup|learning_starts)$")


def quick_overrides() -> dict[str, str]:
    """The ``-S key=value`` overrides of the quick look, read from the command the docs show."""
    command = fenced_block((ROOT / "docs" / "quickstart.md").read_text(), "<!-- quick-command -->")
    words = shlex.split(command.replace("\\\n", " "))
    assert words[:4] == ["dvc", "exp", "run", "dvc.yaml"], words[:4]
    pairs = [words[i + 1] for i, w in enumerate(words) if w in ("-S", "--set-param")]
    assert len(pairs) == sum(w.startswith("-") for w in words[4:]), "only -S options expected"
    return dict(p.split("=", 1) for p in pairs)


def stage_params(params: dict) -> dict[str, set[str]]:
    """Stage name -> the dotted params.yaml keys it depends on (a whole section expands to its keys)."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    out = {}
    for name, stage in stages.items():
        keys: set[str] = set()
        for entry in stage.get("params", []):
            for key in entry if isinstance(entry, dict) else [entry]:
                if "." in key:
                    keys.add(key)
                else:
                    keys |= {f"{key}.{k}" for k in params[key]}
        out[name] = keys
    return out


def budget_keys(keys: set[str]) -> set[str]:
    return {k for k in keys if BUDGET_NAME.search(k.split(".")[-1]) and k not in NOT_BUDGETS}


def uncovered(per_stage: dict[str, set[str]], quick: dict[str, str]) -> dict[str, list[str]]:
    """Stage -> its budget settings that ``quick`` leaves at full size."""
    return {
        s: sorted(budget_keys(k) - set(quick)) for s, k in per_stage.items() if budget_keys(k) - set(quick)
    }


def test_the_quick_profile_covers_every_budget_of_every_stage() -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    per_stage = stage_params(params)
    assert {"generate", "bc", "online_scratch", "td3", "evaluate"} <= set(per_stage)
    missed = uncovered(per_stage, quick_overrides())
    assert not missed, f"budget settings the quick profile leaves at full size: {missed}"
    for stage, keys in per_stage.items():
        if stage != "report":
            assert budget_keys(keys), f"{stage}: no budget setting found; is BUDGET_NAME still right?"


def test_the_quick_profile_only_shrinks_settings_that_exist() -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for key, value in quick_overrides().items():
        section, name = key.split(".")
        assert name in params.get(section, {}), f"{key}: not in params.yaml"
        assert 0 < float(value) < float(params[section][name]), f"{key}={value} does not shrink it"


def test_the_budget_check_sees_a_stage_the_profile_misses() -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    quick = quick_overrides()
    del quick["online.steps"]  # the paper's 500,000-step run back at full size
    assert uncovered(stage_params(params), quick) == {"online_scratch": ["online.steps"]}
    assert "env.episode_steps" not in budget_keys({"env.episode_steps", "generate.episodes"})


# --- generated pages ------------------------------------------------------------------------------


def _hooks():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import hooks
    finally:
        sys.path.pop(0)
    return hooks


def test_the_cli_reference_is_written_from_the_typer_app() -> None:
    import typer.main

    from flock.cli import app

    text = _hooks().cli_reference()
    command = typer.main.get_command(app)
    for name, sub in command.commands.items():
        assert f"`flock {name}`" in text
        for child in getattr(sub, "commands", {}):
            assert f"`flock {name} {child}`" in text
    assert "--stage" in text and "--seeds" in text


def test_the_schema_page_lists_every_stored_field() -> None:
    from flock.data.dataset import field_docs

    text = _hooks().dataset_schema()
    for message, fields in field_docs().items():
        assert f"### `{message}`" in text
        for name in fields:
            assert f"| `{name}` |" in text


# --- results pages written from the pipeline's outputs ------------------------------------------------

QUICK_REPORT = FIXTURES / "quick-report"


def _gen():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import gen_results
    finally:
        sys.path.pop(0)
    return gen_results


def _pages(tmp_path: Path) -> Path:
    """A copy of the pages the generator rewrites, to write into."""
    (tmp_path / "docs").mkdir(parents=True)
    for page in ("README.md", "docs/results.md"):
        (tmp_path / page).write_text((ROOT / page).read_text())
    return tmp_path


def test_the_main_job_block_is_the_report_value_for_value(tmp_path: Path) -> None:
    from flock.pipeline.plots import POLICY_LABELS, report_tables

    gen = _gen()
    root = _pages(tmp_path)
    data = json.loads((QUICK_REPORT / "report.json").read_text())
    assert gen.run(QUICK_REPORT, None, check=False, root=root) == ["docs/results.md"]
    page = (root / "docs" / "results.md").read_text()
    assert report_tables(data).strip() in page  # the function that writes report.md's tables
    for name, result in data["results"].items():
        assert f"| {POLICY_LABELS[name]} | {result['mean_reward']:.1f} |" in page
        assert f"| {result['normalized_score']:.3f} |" in page
    assert gen.run(QUICK_REPORT, None, check=True, root=root) == []
    tampered = page.replace(f"| {data['results']['bc']['normalized_score']:.3f} |", "| 0.123 |", 1)
    (root / "docs" / "results.md").write_text(tampered)
    assert gen.run(QUICK_REPORT, None, check=True, root=root) == ["docs/results.md"]
    assert (root / "README.md").read_text() == (ROOT / "README.md").read_text()


def test_the_seed_block_comes_from_aggregate_json(tmp_path: Path) -> None:
    from flock.pipeline.aggregate import run_aggregate

    scores = {"bc": [0.95, 0.99, 0.97, 0.96, 0.98], "offline": [0.97, 0.98, 1.01, 0.99, 1.00]}
    for group, values in scores.items():
        for k, v in enumerate(values):
            run = tmp_path / "seeds" / group / f"seed_{k}"
            run.mkdir(parents=True)
            result = {"normalized_score": v, "mean_reward": -60.0, "episodes": 1000}
            result.update(random_reward=-885.3, expert_reward=-54.5)
            (run / "evaluation.json").write_text(json.dumps(result))
            (run / "metrics.json").write_text(json.dumps({"stage": group, "final": {}}))
    run_aggregate(tmp_path / "seeds", tmp_path / "seeds" / "report")
    gen = _gen()
    root = _pages(tmp_path / "pages")
    assert sorted(gen.run(None, tmp_path / "seeds" / "report", check=False, root=root)) == [
        "README.md",
        "docs/results.md",
    ]
    for page in ("README.md", "docs/results.md"):
        text = (root / page).read_text()
        assert "| behaviour cloning | 5 | 0.970 | [" in text
        assert "| 0.970 | 0.950, 0.990, 0.970, 0.960, 0.980 |" in text
        assert "| offline > behaviour cloning | 0.82 |" in text
        assert "online Double DQN from scratch (the paper's run)" not in text.split("end generated: seeds")[0]


def test_a_page_without_its_block_is_one_clear_error(tmp_path: Path) -> None:
    gen = _gen()
    root = _pages(tmp_path)
    (root / "docs" / "results.md").write_text("# Results\n\nno block here\n")
    with pytest.raises(gen.GenerateError, match="no block 'main job'"):
        gen.run(QUICK_REPORT, None, check=False, root=root)


# --- plots a reader can read ---------------------------------------------------------------------


def test_learning_curves_plot_the_normalized_score_on_an_axis_that_shows_the_gaps(tmp_path, monkeypatch):
    from flock.pipeline import plots

    curves = {}
    for name, values in {
        "online_scratch": [-0.6, 0.2, 0.7, 0.93, 0.91, 0.95],
        "online": [0.985, 0.99, 0.992, 0.99, 0.991, 0.99],
        "bc": [0.95, 0.96, 0.964, 0.97],
        "offline": [0.97, 0.98, 0.985],
    }.items():
        rows = ["step,eval_reward,eval_score"] + [f"{i},0,{v}" for i, v in enumerate(values)]
        (tmp_path / f"{name}.csv").write_text("\n".join(rows) + "\n")
        curves[name] = tmp_path / f"{name}.csv"
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    plots.plot_learning_curves(curves, (-885.0, -54.0), tmp_path / "curves.png")
    (fig,) = figures
    first, bc_axis = fig.axes[0], fig.axes[1]
    assert "normalized score" in first.get_ylabel()
    low, high = first.get_ylim()
    assert 0.0 < low <= 0.9 and high >= 1.0  # 0.93 against 0.99 is visible; -0.6 is off the axis
    assert any(list(line.get_ydata()) == [1.0, 1.0] for line in first.get_lines())  # the expert's 1.0
    assert "below" in first.get_title()
    assert bc_axis.get_ylim()[0] >= 0.85  # BC between 0.95 and 0.97: an axis of a few hundredths


def test_score_axis_keeps_three_quarters_of_low_scores_and_the_expert_in_view() -> None:
    from flock.pipeline.plots import score_axis

    values = np.array([0.1, 0.3, 0.5, 0.6])
    low, high = score_axis(values)
    assert low <= np.quantile(values, 0.25) and high >= 1.02
    assert score_axis(np.array([np.nan])) == (-0.1, 1.02)


def test_generated_text_keeps_placeholders_and_asterisks_as_text() -> None:
    hooks = _hooks()
    text = (
        "* `--out <path>`: run folders OUT/<group>/seed_<k>/ of a* and a*_c\n```console\n$ flock <cmd>\n```"
    )
    out = hooks.escape_outside_code(text)
    assert out.startswith(
        "* `--out <path>`: run folders OUT/&lt;group&gt;/seed_&lt;k&gt;/ of a\\* and a\\*_c"
    )
    assert out.endswith("```console\n$ flock <cmd>\n```")


def test_the_many_learners_page_joins_the_navigation_once_it_exists(tmp_path: Path) -> None:
    hooks = _hooks()
    nav = [{"Home": "index.md"}, {"Memory and radii": "radii.md"}, {"Seeds and sweeps": "seeds_sweeps.md"}]
    config = {"docs_dir": str(tmp_path), "nav": [dict(item) for item in nav]}
    assert hooks.on_config(config)["nav"] == nav
    (tmp_path / "many_learners.md").write_text("# Many learners\n")
    assert [list(item.values())[0] for item in hooks.on_config(config)["nav"]] == [
        "index.md",
        "radii.md",
        "many_learners.md",
        "seeds_sweeps.md",
    ]
    assert len(hooks.on_config(config)["nav"]) == 4  # not added twice


def test_api_pages_drop_sphinx_roles() -> None:
    html = 'see :func:<code>flock.rollout.rollout</code> and :class:<code class="x">~flock.errors.FlockError</code>'
    assert _hooks().on_page_content(html) == (
        'see <code>flock.rollout.rollout</code> and <code class="x">flock.errors.FlockError</code>'
    )


def heading_anchors(page: Path) -> set[str]:
    """The anchors the docs site gives ``page``'s headings (Python-Markdown's ``toc`` slugs)."""
    anchors = set()
    for line in page.read_text().splitlines():
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            text = re.sub(r"[^\w\s-]", "", m.group(1)).strip().lower()
            anchors.add(re.sub(r"[-\s]+", "-", text))
    return anchors


def broken_anchor_links(docs: Path) -> list[str]:
    """Every ``page.md#anchor`` link in ``docs`` whose page has no heading with that anchor."""
    broken = []
    link = re.compile(r"\]\(([\w./-]+\.md)#([\w-]+)\)")
    for page in sorted(docs.rglob("*.md")):
        for target, anchor in link.findall(page.read_text()):
            dest = (page.parent / target).resolve()
            if not dest.is_file() or anchor not in heading_anchors(dest):
                broken.append(f"{page.relative_to(docs)}: {target}#{anchor}")
    return broken


def test_every_link_to_a_section_of_a_page_finds_its_heading() -> None:
    assert heading_anchors(ROOT / "docs" / "spec.md") >= {"3-reward-the-papers-equations-1-to-3", "6-flocking-metrics"}
    assert not broken_anchor_links(ROOT / "docs")


def test_the_anchor_check_sees_a_link_to_a_missing_heading(tmp_path: Path) -> None:
    (tmp_path / "a.md").write_text("# A page\n\n## 2. The second part (of it)\n")
    (tmp_path / "b.md").write_text("[ok](a.md#2-the-second-part-of-it) and [bad](a.md#2-second-part)\n")
    assert broken_anchor_links(tmp_path) == ["b.md: a.md#2-second-part"]
