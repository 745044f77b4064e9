"""The README is the first thing users read, and docs/ what they read next: every command shown in them
must exist and parse, every config key and file they name must exist, their YAML examples must be valid
configs, and the README's Python example must run. The generated references and benchmark tables are
checked in tests/test_docs.py.
"""
from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from test_docs import SIM_END, SIM_START, START, END, PipelineConfig, between

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = sorted((REPO / "docs").glob("*.md"))
README_LIMIT = 15_000  # bytes: a user's guide; the references live in docs/


def _readme() -> str:
    return README.read_text(encoding="utf-8")


def _pages() -> dict[str, str]:
    """README.md and every docs/*.md, by path relative to the repository."""
    return {str(p.relative_to(REPO)): p.read_text(encoding="utf-8") for p in [README, *DOCS]}


def _without_generated(text: str) -> str:
    for start, end in ((START, END), (SIM_START, SIM_END)):
        if start in text:
            text = text.replace(between(text, start, end), "")
    return text


def _shell_commands(text: str) -> list[str]:
    """Commands in sh/bash/console code blocks (continuation lines joined, comments dropped)."""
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


def _inline_commands(text: str) -> list[str]:
    """Commands quoted inline (`rsm-graph ...`, `.venv/bin/python benchmarks/...`), e.g. in result tables."""
    return [c for c in re.findall(r"`((?:rsm-graph|\.venv/bin/python) [^`]+)`", text)]


def test_readme_is_a_users_guide_of_bounded_size():
    size = len(_readme().encode("utf-8"))
    assert size <= README_LIMIT, f"README.md is {size} bytes; move reference material to docs/"


def test_readme_links_every_docs_page():
    links = set(re.findall(r"\]\((docs/[\w.-]+\.md)\)", _readme()))
    for page in DOCS:
        assert f"docs/{page.name}" in links, f"README does not link docs/{page.name}"
    for link in links:
        assert (REPO / link).exists(), f"README links a missing page: {link}"


def test_every_config_key_named_in_the_docs_exists():
    from rsm_graph.config import describe

    keys = {k for k, *_ in describe(PipelineConfig)}
    sections = {k.split(".")[0] for k in keys}
    named = set()
    for where, text in _pages().items():
        outside = _without_generated(text)
        # dotted keys written as `section.key` in prose, and keys of YAML examples under a known section
        named |= {k for k in re.findall(r"`((?:%s)\.[a-z_.]+)`" % "|".join(sorted(sections)), outside)
                  if not re.search(r"\.(tum|g2o|yaml|json|png|pgm|py|csv|md)$", k)}  # file names, not keys
        for block in re.findall(r"```yaml\n(.*?)```", outside, flags=re.S):
            if block.startswith("# simulator"):
                continue  # checked against SimConfig below
            section = None
            for line in block.splitlines():
                m = re.match(r"^([a-z_]+):", line)
                if m:
                    section = m.group(1)
                    assert section in sections, f"{where}: YAML example uses unknown section {section!r}"
                    continue
                m = re.match(r"^\s+([a-z_]+):", line)
                if m and section:
                    named.add(f"{section}.{m.group(1)}")
    assert named, "the documentation names no config keys"
    unknown = sorted(k for k in named if k not in keys and not any(x.startswith(k + ".") for x in keys))
    assert not unknown, f"the documentation names config keys that do not exist: {unknown}"


def test_yaml_examples_are_valid_configs():
    import yaml

    from rsm_graph.config import from_dict
    from rsm_graph.sim.simulate import SimConfig

    kinds = set()
    for where, text in _pages().items():
        for block in re.findall(r"```yaml\n(.*?)```", text, flags=re.S):
            cls = SimConfig if block.startswith("# simulator") else PipelineConfig
            kinds.add(cls.__name__)
            from_dict(cls, yaml.safe_load(block))  # raises ConfigError on an unknown key or a bad value
    assert kinds == {"SimConfig", "PipelineConfig"}


def test_quickstart_is_exactly_make_demo_and_make_test():
    quick = _readme().split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    cmds = _shell_commands(quick)
    assert cmds[:2] == ["make demo", "make test"]


def _check_command(cmd: str, where: str, parser, makefile: str) -> None:
    argv = shlex.split(cmd)
    if argv[0] == "make":
        for target in argv[1:]:
            assert re.search(rf"^{re.escape(target)}:", makefile, flags=re.M), f"{where}: no make target {target}"
    elif argv[0] == "rsm-graph":
        try:
            parser.parse_args(argv[1:])
        except SystemExit as exc:
            pytest.fail(f"{where}: command does not parse: {cmd} (exit {exc.code})")
    elif argv[0] in (".venv/bin/python", "python"):
        if argv[1:3] == ["-m", "pytest"]:
            for arg in argv[3:]:
                if arg.startswith("tests/"):
                    assert (REPO / arg).exists(), f"{where}: runs a missing test file: {cmd}"
            return
        script = next((a for a in argv[1:] if a.endswith(".py")), None)
        assert script, f"{where}: a python command without a script: {cmd}"
        assert (REPO / script).exists(), f"{where}: runs a missing script: {cmd}"
        _check_script_options(REPO / script, argv[argv.index(script) + 1:], where, cmd)


def _check_script_options(script: Path, args: list[str], where: str, cmd: str) -> None:
    """Options given to a benchmark script must be among those its source declares."""
    if script.parent.name != "benchmarks":
        return
    declared = set(re.findall(r"add_argument\(\s*\"(--[a-z-]+)\"", script.read_text(encoding="utf-8")))
    for a in args:
        if a.startswith("--") and a.split("=")[0] not in declared | {"--help"}:
            pytest.fail(f"{where}: {script.name} has no option {a}: {cmd}")


def _options_of(parser, command: str) -> set[str] | None:
    """The options ``rsm-graph COMMAND --help`` lists, or None if there is no such command."""
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            parser.parse_args([command, "--help"])
    except SystemExit as exc:
        if exc.code != 0:
            return None
    return set(re.findall(r"(--[a-z][a-z0-9-]*)", out.getvalue()))


def test_every_documented_command_exists_and_parses():
    from rsm_graph.cli import build_parser

    makefile = (REPO / "Makefile").read_text()
    parser = build_parser()
    total = 0
    for where, text in _pages().items():
        cmds = _shell_commands(text)
        total += sum(c.startswith("rsm-graph") for c in cmds)
        for cmd in cmds:  # complete commands: they must parse as written
            _check_command(cmd, where, parser, makefile)
        for cmd in _inline_commands(text):  # quoted in prose, often a synopsis: names and options must exist
            argv = cmd.split()
            if argv[0] == ".venv/bin/python":
                _check_command(cmd, where, parser, makefile)
                continue
            options = _options_of(parser, argv[1])
            assert options is not None, f"{where}: no command {argv[1]!r}: `{cmd}`"
            for opt in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", cmd):
                assert opt in options, f"{where}: rsm-graph {argv[1]} has no option {opt}: `{cmd}`"
    assert total >= 10


def test_the_option_check_catches_a_wrong_option():
    with pytest.raises(pytest.fail.Exception, match="no option --nosuch"):
        _check_script_options(REPO / "benchmarks" / "radish.py", ["--nosuch"], "test", "radish.py --nosuch")


def test_readme_states_the_demo_log_command_the_tests_check():
    from rsm_graph.commands.demo import REGENERATE
    from test_sim_simulate import DEMO_ARGS

    from rsm_graph.cli import build_parser

    assert REGENERATE in _readme()
    parser = build_parser()
    documented = vars(parser.parse_args(shlex.split(REGENERATE)[1:]))
    tested = vars(parser.parse_args(DEMO_ARGS + ["--out", "data"]))
    assert {k: v for k, v in documented.items() if k != "_main"} == {k: v for k, v in tested.items() if k != "_main"}


def test_files_named_in_the_docs_exist():
    for where, text in _pages().items():
        for path in re.findall(r"`((?:data|configs|benchmarks|rsm_graph|tests|docs)/[\w./-]+)`", text):
            assert (REPO / path.rstrip("/")).exists(), f"{where} mentions a missing file: {path}"


def test_python_api_example_runs(capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    block = _readme().split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", block, flags=re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    assert capsys.readouterr().out.strip(), "the example prints nothing"
