"""The README is the first thing users read: its commands must exist and parse, its config reference must
be exactly the code's, and its Python example must run.

The config reference between the ``config-reference`` markers is generated from
``rsm_graph.config.describe(PipelineConfig)``; after changing a config field run
``.venv/bin/python tests/test_readme.py`` to rewrite it.
"""
from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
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
    from rsm_graph.config import PipelineConfig, describe

    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, tp, default, help_text in describe(cls or PipelineConfig):
        cell = help_text.replace("|", "\\|")
        lines.append(f"| `{key}` | {tp.replace('|', 'or')} | `{_default_text(default)}` | {cell} |")
    return "\n".join(lines)


def _readme() -> str:
    return README.read_text(encoding="utf-8")


def _shell_commands(text: str) -> list[str]:
    """Commands in the README's sh/bash/console code blocks (continuation lines joined, comments dropped)."""
    cmds = []
    for block in re.findall(r"```(?:sh|bash|console)\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split(" #")[0].strip()
            if line.startswith("$ "):
                line = line[2:]
            if line and not line.startswith("#"):
                cmds.append(line)
    return cmds


def _sim_reference() -> str:
    from rsm_graph.sim.simulate import SimConfig

    return config_reference(SimConfig)


def _between(text: str, start: str, end: str) -> str:
    assert start in text and end in text, f"README lacks the {start} / {end} markers"
    return text.split(start, 1)[1].split(end, 1)[0].strip()


def test_config_reference_is_generated_from_the_code():
    stale = "is stale: run .venv/bin/python tests/test_readme.py"
    assert _between(_readme(), START, END) == config_reference(), "README config reference " + stale
    assert _between(_readme(), SIM_START, SIM_END) == _sim_reference(), "README simulator reference " + stale


def test_every_config_key_named_in_the_readme_exists():
    from rsm_graph.config import describe
    from rsm_graph.config import PipelineConfig

    keys = {k for k, *_ in describe(PipelineConfig)}
    sections = {k.split(".")[0] for k in keys}
    outside = _readme().replace(_between(_readme(), START, END), "").replace(_between(_readme(), SIM_START, SIM_END), "")
    # dotted keys written as `section.key` in prose, and keys of YAML examples under a known section
    named = {k for k in re.findall(r"`((?:%s)\.[a-z_.]+)`" % "|".join(sorted(sections)), outside)
             if not re.search(r"\.(tum|g2o|yaml|json|png|pgm|py|csv)$", k)}  # file names, not keys
    for block in re.findall(r"```yaml\n(.*?)```", outside, flags=re.S):
        if block.startswith("# simulator"):
            continue  # checked against SimConfig below
        section = None
        for line in block.splitlines():
            m = re.match(r"^([a-z_]+):", line)
            if m:
                section = m.group(1)
                assert section in sections, f"README YAML example uses unknown section {section!r}"
                continue
            m = re.match(r"^\s+([a-z_]+):", line)
            if m and section:
                named.add(f"{section}.{m.group(1)}")
    assert named, "the README names no config keys"
    unknown = sorted(k for k in named if k not in keys and not any(x.startswith(k + ".") for x in keys))
    assert not unknown, f"README names config keys that do not exist: {unknown}"


def test_readme_yaml_examples_are_valid_configs():
    import yaml

    from rsm_graph.config import from_dict
    from rsm_graph.config import PipelineConfig
    from rsm_graph.sim.simulate import SimConfig

    blocks = re.findall(r"```yaml\n(.*?)```", _readme(), flags=re.S)
    assert len(blocks) >= 2
    for block in blocks:
        cls = SimConfig if block.startswith("# simulator") else PipelineConfig
        from_dict(cls, yaml.safe_load(block))  # raises ConfigError on an unknown key or a bad value


def test_quickstart_is_exactly_make_demo_and_make_test():
    quick = _readme().split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    cmds = _shell_commands(quick)
    assert cmds[:2] == ["make demo", "make test"]


def test_every_readme_command_exists_and_parses():
    from rsm_graph.cli import build_parser

    makefile = (REPO / "Makefile").read_text()
    cmds = _shell_commands(_readme())
    rsm = [c for c in cmds if c.startswith("rsm-graph")]
    assert len(rsm) >= 10
    parser = build_parser()
    for cmd in cmds:
        argv = shlex.split(cmd)
        if argv[0] == "make":
            for target in argv[1:]:
                assert re.search(rf"^{re.escape(target)}:", makefile, flags=re.M), f"no make target {target}"
        elif argv[0] == "rsm-graph":
            try:
                parser.parse_args(argv[1:])
            except SystemExit as exc:
                pytest.fail(f"README command does not parse: {cmd} (exit {exc.code})")
        elif argv[0] in (".venv/bin/python", "python"):
            script = next((a for a in argv[1:] if a.endswith(".py")), None)
            if script:
                assert (REPO / script).exists(), f"README runs a missing script: {cmd}"


def test_readme_states_the_demo_log_command_the_tests_check():
    from rsm_graph.commands.demo import REGENERATE
    from test_sim_simulate import DEMO_ARGS

    from rsm_graph.cli import build_parser

    assert REGENERATE in _readme()
    parser = build_parser()
    documented = vars(parser.parse_args(shlex.split(REGENERATE)[1:]))
    tested = vars(parser.parse_args(DEMO_ARGS + ["--out", "data"]))
    assert {k: v for k, v in documented.items() if k != "_main"} == {k: v for k, v in tested.items() if k != "_main"}


def test_readme_files_exist():
    for path in re.findall(r"`((?:data|configs|benchmarks|rsm_graph|tests)/[\w./-]+)`", _readme()):
        assert (REPO / path).exists(), f"README mentions a missing file: {path}"


def test_python_api_example_runs(capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    block = _readme().split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", block, flags=re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    assert capsys.readouterr().out.strip(), "the example prints nothing"


def _replace(text: str, start: str, end: str, body: str) -> str:
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{body}\n{end}{tail}"


if __name__ == "__main__":
    from rsm_graph.atomic import write_text

    text = _replace(_readme(), START, END, config_reference())
    write_text(README, _replace(text, SIM_START, SIM_END, _sim_reference()))
    print(f"rewrote the config references in {README}", file=sys.stderr)
