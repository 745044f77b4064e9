"""A wheel that works: built from a copy of the sources, installed into a fresh virtual environment, run
from a folder with no checkout in sight. The dependencies (gtsam, numpy, ...) come from the interpreter
running the tests, so nothing is downloaded but the build backend (from the package index, when pip's
cache does not have it)."""
from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def _site_dirs() -> list[str]:
    """The test interpreter's package folders (not the checkout, not the standard library)."""
    return [p for p in sys.path if p and os.path.isdir(p) and ("site-packages" in p or "dist-packages" in p)]


@pytest.fixture(scope="module")
def installed(repo_root, tmp_path_factory):
    base = tmp_path_factory.mktemp("install")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(repo_root / name, src / name)
    for name in ("rsm_graph", "data", "configs"):  # rsm_graph/data and rsm_graph/configs link to these
        shutil.copytree(repo_root / name, src / name, symlinks=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    wheels = base / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(src)],
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    wheel = next(wheels.glob("rsm_graph-*.whl"))
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / ("Scripts" if os.name == "nt" else "bin") / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    # the dependencies: this interpreter's package folders, after the venv's own (a .pth adds them)
    Path(purelib, "test_dependencies.pth").write_text("\n".join(_site_dirs()) + "\n")
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stdout + inst.stderr
    work = base / "work"  # the cwd of every command: no checkout, no data/ or configs/ beside it
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    return env_dir, py, work, env, Path(purelib)


def _run(installed, *argv, timeout=300):
    env_dir, _py, work, env, _lib = installed
    exe = env_dir / ("Scripts" if os.name == "nt" else "bin") / "rsm-graph"
    return subprocess.run([str(exe), *argv], cwd=work, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_wheel_holds_the_demo_data_and_imports_from_the_venv(installed, repo_root):
    _env_dir, py, work, env, lib = installed
    where = subprocess.run([str(py), "-c", "import rsm_graph, rsm_graph.commands.demo as d; "
                                           "print(rsm_graph.__file__); print(d.DATA); print(d.DEFAULT_CONFIG)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True).stdout.split("\n")
    assert Path(where[0]).is_relative_to(lib), where  # the installed copy, not the checkout
    for name in ("demo.clf.gz", "demo.gt.tum", "demo.relations", "demo.movers.txt.gz"):
        assert Path(where[1], name).read_bytes() == (repo_root / "data" / name).read_bytes()
    assert Path(where[2]).read_text() == (repo_root / "configs" / "default.yaml").read_text()
    assert not Path(where[1]).is_symlink()


def test_installed_demo_and_run_work_without_a_checkout(installed, repo_root):
    _env_dir, _py, work, _env, _lib = installed
    sim = _run(installed, "simulate", "warehouse", "--seed", "1", "--duration", "15", "--out", "sim", "--name", "demo")
    assert sim.returncode == 0, sim.stderr
    demo = _run(installed, "demo", "--log", "sim/demo.clf.gz", "--no-baseline", "--no-progress", "--out", "demo_out")
    assert demo.returncode == 0, demo.stderr
    assert "robust default" in demo.stdout and (work / "demo_out" / "demo.json").is_file()
    with gzip.open(repo_root / "data" / "demo.clf.gz", "rt") as fh:
        lines = [next(fh) for _ in range(66)]
    (work / "small.clf").write_text("".join(lines))
    run = _run(installed, "run", "small.clf", "--out", "run_out", "--no-progress")
    assert run.returncode == 0, run.stderr
    assert {"trajectory.tum", "report.json", "map.pgm"} <= {p.name for p in (work / "run_out").iterdir()}
    helped = _run(installed, "demo", "--help")
    assert helped.returncode == 0 and str(repo_root) not in helped.stdout
