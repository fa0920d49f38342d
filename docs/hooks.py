"""mkdocs hooks: the pages that come from the code are written from it at build time.

* ``<!-- generated: cli -->`` becomes the reference of every ``flock`` command, from the typer
  app itself (so the CLI reference cannot drift from ``flock --help``);
* ``<!-- generated: dataset-schema -->`` becomes the dataset schema, field by field, from the
  schema flock writes into every MCAP file;
* ``many_learners.md`` joins the navigation when it exists;
* the API pages drop the Sphinx roles (``:func:``) in front of the names docstrings cite.

``mkdocs.yml`` names this file under ``hooks:``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

CLI_MARKER = "<!-- generated: cli -->"
SCHEMA_MARKER = "<!-- generated: dataset-schema -->"


def cli_reference() -> str:
    """Markdown of every command's usage, arguments and options, as ``--help`` prints them."""
    import click
    import typer.cli
    import typer.main

    from flock.cli import app

    command = typer.main.get_command(app)
    ctx = click.Context(command, info_name="flock")
    text = typer.cli.get_docs_for_click(obj=command, ctx=ctx, name="flock", title="flock")
    # The page has its own title; the generated one would be a second h1.
    text = text.split("\n", 1)[1].lstrip("\n").replace("\n## ", "\n### ")
    # typer cuts each command's summary short; the whole first line of its help reads better.
    summaries = {name: (sub.help or "").strip().split("\n")[0] for name, sub in command.commands.items()}
    for name, summary in summaries.items():
        text = re.sub(rf"^\* `{name}`: .*$", lambda _, n=name, h=summary: f"* `{n}`: {h}", text, flags=re.M)
    return escape_outside_code(text)


def _entities(text: str) -> str:
    """Markdown-safe plain text: no HTML tags, no emphasis from the asterisks of a* and a*_c."""
    head = text[: len(text) - len(text.lstrip("* "))] if text.startswith("* ") else ""
    body = text[len(head) :]
    return head + body.replace("<", "&lt;").replace(">", "&gt;").replace("*", "\\*")


def escape_outside_code(text: str) -> str:
    """Plain text outside code spans and fences made safe: ``OUT/<group>`` is not HTML, ``a*`` no emphasis."""
    out, fenced = [], False
    for line in text.split("\n"):
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced:
            parts = line.split("`")
            line = "`".join(p if i % 2 else _entities(p) for i, p in enumerate(parts))
        out.append(line)
    return "\n".join(out)


def dataset_schema() -> str:
    """One table per stored message: field number, name, protobuf type and what it holds."""
    from google.protobuf import descriptor_pb2

    from flock.data.dataset import SCHEMA_VERSION, field_docs, schema_data

    docs = field_docs()
    files = descriptor_pb2.FileDescriptorSet.FromString(schema_data())
    types = {v: k.removeprefix("TYPE_").lower() for k, v in descriptor_pb2.FieldDescriptorProto.Type.items()}
    parts = [f"Schema version {SCHEMA_VERSION}.", ""]
    for message in files.file[0].message_type:
        parts += [f"### `{message.name}`", "", "| # | field | type | what it holds |", "|---:|---|---|---|"]
        for f in message.field:
            repeated = f.label == descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED
            kind = ("repeated " if repeated else "") + types[f.type]
            doc = escape_outside_code(docs[message.name][f.name]).replace("|", "\\|")
            parts.append(f"| {f.number} | `{f.name}` | {kind} | {doc} |")
        parts.append("")
    return "\n".join(parts)


def on_config(config: Any, **_: Any) -> Any:
    """Add the many-learners page to the navigation once it is written."""
    docs = Path(config["docs_dir"])
    nav = config.get("nav") or []
    listed = {str(v) for item in nav if isinstance(item, dict) for v in item.values()}
    if (docs / "many_learners.md").is_file() and "many_learners.md" not in listed:
        at = next((i for i, item in enumerate(nav) if "radii.md" in str(item)), len(nav) - 1)
        nav.insert(at + 1, {"Many learners": "many_learners.md"})
    return config


SPHINX_ROLE = re.compile(r":(?:meth|func|class|mod|attr|data|exc|obj):(<code[^>]*>)~?")


def on_page_content(html: str, **_: Any) -> str:
    """Docstrings cite code Sphinx-style (``:func:`name```); on the API pages the name alone reads better."""
    return SPHINX_ROLE.sub(r"\1", html)


def on_page_markdown(markdown: str, **_: Any) -> str:
    """Replace the generation markers by what they stand for."""
    if CLI_MARKER in markdown:
        markdown = markdown.replace(CLI_MARKER, cli_reference())
    if SCHEMA_MARKER in markdown:
        markdown = markdown.replace(SCHEMA_MARKER, dataset_schema())
    return markdown
