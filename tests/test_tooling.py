"""The project's static checks, run from the suite so that one pytest call fails on any of them.

- import-linter: the layers contract in pyproject.toml (games -> teams -> match -> replays ->
  tournament, learners -> server, clients -> CLI), the rules' no-I/O contract and the headless
  server's no-GUI contract, and that the match loop resolves no team specs;
- ruff: the lint rules in pyproject.toml (errors, likely bugs, no global RNG);
- mypy: strict on the packages listed under ``[tool.mypy] files``.

The tools come with the ``test`` extra; without them these tests skip, except under CI.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from arena.testing.skips import require_modules

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGES = PROJECT["tool"]["importlinter"]["root_packages"]


def _need(module: str) -> None:
    require_modules(module, extra="test")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    """Run a tool on this checkout (not on whichever copy the environment installed)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def _contracts() -> list[dict[str, Any]]:
    return list(PROJECT["tool"]["importlinter"]["contracts"])


def _layer_modules(contract: dict[str, Any]) -> list[str]:
    return [name.strip() for layer in contract["layers"] for name in layer.replace("|", ":").split(":")]


def _graph() -> Any:
    import grimp

    return grimp.build_graph(*PACKAGES, include_external_packages=True, cache_dir=None)


def _check(contract: dict[str, Any], graph: Any) -> Any:
    """Check one contract of pyproject.toml against `graph`, as `lint-imports` would."""
    from importlinter.api import read_configuration
    from importlinter.contracts.forbidden import ForbiddenContract
    from importlinter.contracts.layers import LayersContract

    config = read_configuration(str(ROOT / "pyproject.toml"))
    (options,) = [c for c in config["contracts_options"] if c["name"] == contract["name"]]
    kind = {"layers": LayersContract, "forbidden": ForbiddenContract}[options["type"]]
    return kind(name=options["name"], session_options=config["session_options"], contract_options=options).check(
        graph, verbose=False)


def test_the_import_contracts_hold():
    _need("importlinter")
    out = _run("-c", "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())",
               "--no-logo", "--no-cache")
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"Contracts: {len(_contracts())} kept, 0 broken." in out.stdout, out.stdout


def test_every_module_belongs_to_a_layer():
    """A new package outside the layers would escape the contract: each module must be in one, or
    be a package's ``__init__`` that imports only its own layer's modules."""
    _need("importlinter")
    (layers,) = [c for c in _contracts() if c["type"] == "layers" and not c.get("containers")]
    declared = _layer_modules(layers)
    graph = _graph()

    def layer_of(module: str) -> str | None:
        return next((d for d in declared if module == d or module.startswith(d + ".")), None)

    ours = sorted(m for m in graph.modules if m.split(".")[0] in PACKAGES)
    loose = [m for m in ours if layer_of(m) is None]
    assert loose, "the package roots (arena, ai, ...) are expected outside every layer"
    for module in loose:
        is_root = any(d.startswith(module + ".") for d in declared)
        assert is_root, f"{module} is in no layer of the contract: add it to [tool.importlinter] in pyproject.toml"
        imported = {layer_of(m) for m in graph.find_modules_directly_imported_by(module) if m.split(".")[0] in PACKAGES}
        below = {layer_of(d) for d in declared if d.startswith(module + ".")}
        assert imported <= below, f"{module} imports {sorted(map(str, imported - below))} from outside its own layer"


@pytest.mark.parametrize(("importer", "imported"), [
    ("arena.games.base", "arena.match.loop"),     # the rules know no match loop,
    ("arena.games.rts.rules", "ai.team"),         # no teams,
    ("arena.games.soccer.rules", "replays.writer"),
    ("ai.team", "arena.match.loop"),              # a team sees no match loop (the trainer does),
    ("ai.lineup", "arena.matches"),
    ("ai.learners.linear", "ai.learners.train"),  # nor does a learning team reach it through the trainer,
    ("ai.rts.scripted", "replays.reader"),        # nor files,
    ("arena.match.loop", "replays.writer"),       # the loop knows sinks, not the replay writer,
    ("replays.cli", "arena.cli"),                 # a layer below the CLI does not patch it,
    ("replays.reader", "web_viewer.server"),
    ("arena.tournament.runners", "ai.learners.train"),  # siblings stay apart,
    ("web_viewer.server", "arena.cli"),
])
def test_the_layers_contract_catches_an_upward_import(importer, imported):
    _need("importlinter")
    (layers,) = [c for c in _contracts() if c["type"] == "layers" and not c.get("containers")]
    graph = _graph()
    assert _check(layers, graph).kept
    graph.add_import(importer=importer, imported=imported, line_number=1, line_contents="import it")
    assert not _check(layers, graph).kept, f"{importer} -> {imported} should break the layers"


@pytest.mark.parametrize(("importer", "imported"), [
    ("web_viewer.pygame_client.model", "web_viewer.pygame_client.hud"),          # the model draws nothing,
    ("web_viewer.pygame_client.controller", "web_viewer.pygame_client.renderers.squads"),  # input knows no renderer,
    ("web_viewer.pygame_client.renderers.pitch", "web_viewer.pygame_client.hud"),  # the views and the HUD stay apart,
    ("web_viewer.pygame_client.sources", "web_viewer.pygame_client.geometry"),
    ("web_viewer.pygame_client.hud", "web_viewer.pygame_client.app"),
])
def test_the_pygame_clients_layers_catch_an_upward_import(importer, imported):
    _need("importlinter")
    options = _contract("The pygame client's layers")
    assert options.get("exhaustive"), "a module left out of the layers fails the contract"
    graph = _graph()
    assert _check(options, graph).kept
    graph.add_import(importer=importer, imported=imported, line_number=1, line_contents="import it")
    assert not _check(options, graph).kept, f"{importer} -> {imported} should break the client's layers"


def _contract(name_start: str) -> dict[str, Any]:
    (contract,) = [c for c in _contracts() if c["name"].startswith(name_start)]
    return contract


@pytest.mark.parametrize(("contract", "importer", "imported"), [
    ("Game rules do no I/O", "arena.games.soccer.rules", "time"),
    ("Game rules do no I/O", "arena.games.rts.rules", "socket"),
    ("Game rules do no I/O", "arena.games.base", "websockets"),
    ("Game rules do no I/O", "arena.games.scenarios", "threading"),
    ("The match loop plays Team objects", "arena.match.loop", "ai.registry"),
    ("The match loop plays Team objects", "arena.match.runner", "ai.lineup"),
    ("The headless server", "web_viewer.server", "web_viewer.pygame_client"),  # pygame, one step away
    ("The headless server", "web_viewer.live", "ai.learners.experiment"),      # matplotlib, one step away
])
def test_the_forbidden_contracts_catch_a_planted_import(contract, importer, imported):
    _need("importlinter")
    options = _contract(contract)
    graph = _graph()
    assert _check(options, graph).kept
    graph.add_import(importer=importer, imported=imported, line_number=1, line_contents="import it")
    assert not _check(options, graph).kept


def test_ruff_finds_nothing():
    _need("ruff")
    out = _run("-m", "ruff", "check", "--no-cache", "--output-format", "concise", ".")
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_rejects_a_global_rng():
    _need("ruff")
    code = "import random\n\nimport numpy as np\n\nx = random.random()\ny = np.random.rand(3)\nz = random.Random(3).random()\n"
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise",
                          "--stdin-filename", "arena/match/probe.py", "-"], input=code, cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert "probe.py:5:5: TID251" in out.stdout and "probe.py:6:5: NPY002" in out.stdout, out.stdout
    assert ":7:" not in out.stdout, "a seeded Random is allowed"


@pytest.mark.slow
def test_mypy_strict_passes():
    _need("mypy")
    out = _run("-m", "mypy")
    assert out.returncode == 0, out.stdout + out.stderr
    checked = PROJECT["tool"]["mypy"]["files"]
    assert {"arena/games", "arena/match", "replays"} <= set(checked)


def test_the_packages_ship_py_typed():
    data = PROJECT["tool"]["setuptools"]["package-data"]["*"]
    assert "py.typed" in data
    for package in PACKAGES:
        assert (ROOT / package / "py.typed").is_file(), f"{package}/py.typed is missing"
