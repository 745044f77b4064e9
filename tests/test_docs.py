"""The generated parts of the documentation must be exactly what their sources say.

* docs/config.md's reference (between the ``config-reference`` markers) is
  ``rsm_graph.config.describe(PipelineConfig)``, docs/simulator.md's (``sim-reference``) the same for
  ``SimConfig``; after changing a config field run ``.venv/bin/python tests/test_docs.py`` to rewrite both.
* The benchmark tables of README.md and docs/benchmarks.md (``bench:NAME`` markers) are rendered by
  ``benchmarks/make_docs.py`` from the committed ``benchmarks/results/*.json``; after re-running a
  benchmark with ``--json`` run ``.venv/bin/python benchmarks/make_docs.py``.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from rsm_graph.config import PipelineConfig  # the pipeline config class documented in docs/config.md

REPO = Path(__file__).resolve().parents[1]
CONFIG_DOC = REPO / "docs" / "config.md"
SIM_DOC = REPO / "docs" / "simulator.md"
START, END = "<!-- config-reference:start -->", "<!-- config-reference:end -->"
SIM_START, SIM_END = "<!-- sim-reference:start -->", "<!-- sim-reference:end -->"


def _default_text(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_default_text(v) for v in value) + "]"
    return str(value)


def config_reference(cls=None) -> str:
    from rsm_graph.config import describe

    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, tp, default, help_text in describe(cls or PipelineConfig):
        cell = help_text.replace("|", "\\|")
        lines.append(f"| `{key}` | {tp.replace('|', 'or')} | `{_default_text(default)}` | {cell} |")
    return "\n".join(lines)


def sim_reference() -> str:
    from rsm_graph.sim.simulate import SimConfig

    return config_reference(SimConfig)


def between(text: str, start: str, end: str) -> str:
    assert start in text and end in text, f"the {start} / {end} markers are missing"
    return text.split(start, 1)[1].split(end, 1)[0].strip()


def _replace(text: str, start: str, end: str, body: str) -> str:
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{body}\n{end}{tail}"


def make_docs():
    """benchmarks/make_docs.py as a module (benchmarks/ is a folder of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location("make_docs", REPO / "benchmarks" / "make_docs.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_docs", module)
    spec.loader.exec_module(module)
    return module


STALE = "is stale: run .venv/bin/python tests/test_docs.py"


def test_config_reference_is_generated_from_the_code():
    assert between(CONFIG_DOC.read_text(encoding="utf-8"), START, END) == config_reference(), \
        "docs/config.md " + STALE


def test_simulator_reference_is_generated_from_the_code():
    assert between(SIM_DOC.read_text(encoding="utf-8"), SIM_START, SIM_END) == sim_reference(), \
        "docs/simulator.md " + STALE


def test_config_reference_lists_every_section():
    from rsm_graph.config import describe

    sections = {k.split(".")[0] for k, *_ in describe(PipelineConfig)}
    text = between(CONFIG_DOC.read_text(encoding="utf-8"), START, END)
    assert {"sensor", "matcher", "loop_closure", "backend"} <= sections
    for s in sections:
        assert f"| `{s}" in text, f"docs/config.md lacks the {s} section"


def test_benchmark_tables_are_generated_from_the_committed_results():
    md = make_docs()
    results = md.load_results()
    assert results, "benchmarks/results/ holds no results file"
    texts = {str(p.relative_to(REPO)): p.read_text(encoding="utf-8") for p in md.TARGETS}
    md.check_coverage(results, texts)
    for where, text in texts.items():
        assert md.sections_in(text), f"{where} has no bench: section"
        assert md.render(text, results, where) == text, \
            f"{where} is stale: run .venv/bin/python benchmarks/make_docs.py"


def _scaled(value, factor: float):
    if isinstance(value, float):
        return value * factor
    if isinstance(value, dict):
        return {k: _scaled(v, factor) for k, v in value.items()}
    if isinstance(value, list):
        return [_scaled(v, factor) for v in value]
    return value


def test_generated_tables_follow_the_json():
    """Other figures in a results file give other tables (the sync check can fail), for every file."""
    md = make_docs()
    results = md.load_results()
    for target in md.TARGETS:
        text = target.read_text(encoding="utf-8")
        for name in md.sections_in(text):
            changed = [name] if name in results else list(results)  # the headline draws on every file
            other = dict(results)
            for n in changed:
                other[n] = dict(results[n], results=_scaled(results[n]["results"], 1.37))
            assert md.render(text, other) != text, f"{target.name}: bench:{name} ignores its JSON's figures"
            if name in results:
                other[name] = dict(results[name], commit="0123456789-test")
                assert "0123456789-test" in md.render(text, other)


def test_a_section_without_results_is_an_error():
    md = make_docs()
    text = "<!-- bench:radish:start -->\n<!-- bench:radish:end -->\n"
    with pytest.raises(md.DocsError, match="radish"):
        md.render(text, {}, "doc")
    with pytest.raises(md.DocsError, match="unknown section"):
        md.render("<!-- bench:nosuch:start -->\n<!-- bench:nosuch:end -->", {}, "doc")


if __name__ == "__main__":
    from rsm_graph.atomic import write_text

    write_text(CONFIG_DOC, _replace(CONFIG_DOC.read_text(encoding="utf-8"), START, END, config_reference()))
    write_text(SIM_DOC, _replace(SIM_DOC.read_text(encoding="utf-8"), SIM_START, SIM_END, sim_reference()))
    print(f"rewrote the references in {CONFIG_DOC} and {SIM_DOC}", file=sys.stderr)
