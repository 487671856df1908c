"""README and CI stay in sync: CI runs exactly the README's test command."""

from __future__ import annotations

import configparser
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setup_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Set up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```(?:bash|sh)\n(.+?)\n```", section, flags=re.S)


def test_readme_has_exactly_two_setup_commands() -> None:
    cmds = _setup_commands()
    assert len(cmds) == 2, cmds
    assert all("\n" not in c for c in cmds), "each set-up command is one line"
    assert all("torch==2.13.0" in c for c in cmds), "pin the CPU torch build in the install path"


def test_ci_runs_the_readme_test_command() -> None:
    test_cmd = _setup_commands()[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci, f".ci/run must run the README's test command: {test_cmd!r}"


def _install_lines() -> list[tuple[str, str]]:
    """Every documented `pip install` line, with the file it is in."""
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / ".ci" / "run"]
    return [
        (str(f.relative_to(ROOT)), line.strip())
        for f in files
        for line in f.read_text().splitlines()
        if re.search(r"\bpip3? install\b", line)
    ]


def _torch_extras() -> set[str]:
    """The extras of setup.cfg that list torch (the project itself does not: `pip install .` is torch-free)."""
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    extras = cfg["options.extras_require"]
    return {name for name, reqs in extras.items() if re.search(r"^\s*torch\b", reqs, flags=re.M)}


def _pulls_torch(line: str) -> bool:
    """Whether a pip line installs torch: itself, or this project with an extra that lists it."""
    extras = _torch_extras()
    for cmd in re.split(r"&&|;", line):
        if not re.search(r"\bpip3? install\b", cmd):
            continue
        for token in cmd.split("install", 1)[1].split():
            token = token.strip("\"'")
            if re.match(r"torch\b", token):
                return True
            wanted = token.split("[", 1)[1].rstrip("]").split(",") if "[" in token else []
            if any(extra.strip() in extras for extra in wanted):
                return True
    return False


def test_install_line_detector() -> None:
    assert _pulls_torch('pip install ".[test]"') and _pulls_torch('pip install "uav-oa[torch]"')
    assert _pulls_torch("cd x && pip install -e '.[torch]'") and _pulls_torch("pip install torch")
    assert not _pulls_torch("pip install .") and not _pulls_torch("pip install pyulog")
    assert not _pulls_torch("echo install .")


def test_torch_is_an_extra_and_the_test_extra_brings_it() -> None:
    """The plain install flies the exported networks without PyTorch; training, export and the tests need it."""
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert not re.search(r"^\s*torch\b", cfg["options"]["install_requires"], flags=re.M)
    assert {"torch", "test"} <= _torch_extras()


def test_every_install_line_pins_the_cpu_torch() -> None:
    """An unpinned torch resolves to a multi-GB CUDA build on these machines."""
    lines = _install_lines()
    assert len(lines) >= 3, lines
    bare = [(f, line) for f, line in lines if _pulls_torch(line) and "torch==2.13.0" not in line]
    assert not bare, f"install lines that would pull torch unpinned: {bare}"


def test_ci_runs_in_a_fresh_virtual_environment() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "-m venv" in ci and "/bin/activate" in ci
    assert ci.index("/bin/activate") < ci.index("pip install")


def test_checkers_are_pinned_to_one_version() -> None:
    """A fresh resolve of an open range (mypy 2.5 over 1.10) once broke the README's test command."""
    extras = (ROOT / "setup.cfg").read_text().split("test =", 1)[1].split("\n[", 1)[0]
    for tool in ("ruff", "mypy", "import-linter"):
        assert re.search(rf"^\s*{tool}==\d", extras, flags=re.M), f"{tool} must be pinned with =="
    assert re.search(r"^\s*pytest>=[\d.]+,<[\d.]+", extras, flags=re.M)


def test_the_readme_is_a_manual_and_nothing_reads_like_a_diary() -> None:
    """README <= 300 lines; measurement history lives in docs/ as dated facts, never as a development diary."""
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300
    files = [ROOT / "README.md", ROOT / "models" / "weights" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    diary = [(str(f.relative_to(ROOT)), i + 1, line.strip())
             for f in files for i, line in enumerate(f.read_text().splitlines())
             if re.search(r"\bsessions?[ -]\d|\bsession (one|two|three|four|five)\b", line, flags=re.I)]
    assert not diary, f"diary wording (name the date or the commit instead): {diary[:5]}"


def test_the_import_layers_are_checked() -> None:
    """The README's test command runs import-linter on the layers flight | bags <- sim <- models <- gcs_plugin
    <- uav_oa (flight and bags independent of each other; the application layer on top)."""
    assert "lint-imports" in _setup_commands()[1]
    cfg = (ROOT / "setup.cfg").read_text()
    layers = cfg.split("[importlinter:contract:layers]", 1)[1].split("layers =", 1)[1].split("\n[", 1)[0].split()
    assert layers == ["uav_oa", "gcs_plugin", "models", "sim", "flight", "|", "bags"], layers
    assert "ignore_imports" not in cfg, "a wrong-way import is fixed by moving code, not by an exception"
