"""MkDocs hooks of ballplate's documentation (``mkdocs.yml``: ``hooks``): the pages made from the code
and from a report, so that they cannot drift from either.

- ``reference/cli.md``: every command's ``--help``, from the parser the CLI runs (``ballplate.cli``),
  nested commands included.
- ``reference/api.md``: every name of ``ballplate.__all__``, rendered by mkdocstrings from its
  docstring, and every module's own docstring.
- ``gallery.md``: every figure of a ``ballplate reproduce`` report with its caption (the report's
  ``results.json`` lists them); the folder is ``$BALLPLATE_DOCS_REPORT``, else ``ballplate-report``.
  Without one the build fails and says how to make it.
"""

from __future__ import annotations

import argparse
import json
import os
import pkgutil
import re
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

NOT_DOCUMENTED = {"__version__"}
#: report sections, in the report's order, with their titles
SECTIONS = {"hmi": "The HMI (Fig. 23)", "plant": "Plant validation (Fig. 24)",
            "motor": "Motor validation and identification (Fig. 25-28)",
            "tests_multibody": "Tests 1-6 on the multibody plant (Fig. 29-34)",
            "tests_nonlinear": "Tests 1-6 on the nonlinear plant",
            "agreement": "The compiled and the multibody plant over whole runs",
            "controllers": "The named controllers on the mechanism",
            "controller_limits": "The mechanism's limits on test 3, every controller",
            "paths": "Paths to follow", "analysis": "Loop analysis (ballplate analyze)"}


def _commands(parser: argparse.ArgumentParser, prefix: str):
    """(full command, its parser) for ``parser`` and every subcommand below it, depth first."""
    yield prefix, parser
    for action in parser._actions:   # argparse keeps its subcommands only here
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, f"{prefix} {name}")


def cli_reference() -> str:
    os.environ["COLUMNS"] = "80"     # argparse wraps its help to the terminal's width: the page's
    from ballplate.cli import build_parser
    out = ["# Command line\n", "Every command's `--help`, generated from the parser `ballplate` runs.\n"]
    for name, p in _commands(build_parser(), "ballplate"):
        level = "#" * min(2 + name.count(" ") - 1, 4) if name != "ballplate" else "##"
        out += [f"{level} `{name}`\n", "```text", p.format_help().rstrip(), "```\n"]
    return "\n".join(out)


def _modules() -> list[str]:
    import ballplate
    names = ["ballplate"]
    for m in pkgutil.walk_packages(ballplate.__path__, "ballplate."):
        if not m.name.endswith("__main__"):
            names.append(m.name)
    return sorted(names)


def api_reference() -> str:
    import ballplate
    out = ["# Python API\n",
           "The names of `ballplate.__all__`, importable from the package root (`from ballplate import "
           "simulate`), then every module by its own docstring.\n", "## The package root\n"]
    for name in ballplate.__all__:
        if name in NOT_DOCUMENTED:
            continue
        obj = getattr(ballplate, name)
        module = getattr(obj, "__module__", None) or ballplate._LAZY.get(name)
        if not isinstance(module, str) or not module.startswith("ballplate"):
            module = "ballplate." + ballplate._LAZY[name]
        out += [f"::: {module}.{name}", "    options:", "      heading_level: 3", "      show_root_full_path: false",
                "      show_root_heading: true", ""]
    out.append("## Modules\n")
    for mod in _modules():
        out += [f"::: {mod}", "    options:", "      heading_level: 3", "      members: false",
                "      show_root_heading: true", ""]
    return "\n".join(out)


def _report_folder() -> Path:
    folder = Path(os.environ.get("BALLPLATE_DOCS_REPORT", "ballplate-report"))
    if not (folder / "results.json").is_file():
        raise PluginError(f"the gallery needs a report: {folder}/results.json is missing "
                          "(run `ballplate reproduce --quick --out ballplate-report`, or set BALLPLATE_DOCS_REPORT)")
    return folder


def gallery(config, files) -> str:
    folder = _report_folder()
    res = json.loads((folder / "results.json").read_text())
    figs = res.get("figures") or {}
    if not figs:
        raise PluginError(f"{folder}/results.json lists no figures (made by an older ballplate?)")
    out = ["# Gallery\n", f"The figures of a `ballplate reproduce{' --quick' if res.get('quick') else ''}` report, "
           f"made by ballplate {res.get('version', '')} in {res['elapsed_s']:.0f} s, each with the report's caption. "
           "The report itself (`report.html`) sets every number the paper prints beside ours."
           + (" A quick report shortens the runs (fewer pushes, shorter tests): the captions say what each ran."
              if res.get("quick") else "") + "\n"]
    order = [k for k in SECTIONS if k in figs] + sorted(k for k in figs if k not in SECTIONS)
    for sec in order:
        out.append(f"## {SECTIONS.get(sec, sec.replace('_', ' ').capitalize())}\n")
        for f in figs[sec]:
            src = folder / f["file"]
            uri = "gallery/" + f["file"]
            files.append(File.generated(config, uri, abs_src_path=str(src.resolve())))
            cap = re.sub(r"\s+", " ", f["caption"]).replace("[", "\\[").replace("]", "\\]")
            out += [f"![{cap}]({uri})", f"*{cap}*\n"]
    return "\n".join(out)


def on_files(files, config):
    files.append(File.generated(config, "reference/cli.md", content=cli_reference()))
    files.append(File.generated(config, "reference/api.md", content=api_reference()))
    files.append(File.generated(config, "gallery.md", content=gallery(config, files)))
    return files
