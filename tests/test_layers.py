"""The package's import direction: envs <- common <- crl, gcbc <- zoo (and benchmarks, outside the package)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_contrastive"
# Each layer may import the layers listed for it, and itself; crl and gcbc are side by side.
ALLOWED = {
    "envs": {"envs"},
    "common": {"envs", "common"},
    "crl": {"envs", "common", "crl"},
    "gcbc": {"envs", "common", "gcbc"},
    "zoo": {"envs", "common", "crl", "gcbc", "zoo", ""},
}


def imported_layers(path: Path) -> set[str]:
    """:return: the sub-packages of sb3_contrastive that a module imports ("" for the package itself)"""
    layers = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = [alias.name for alias in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "sb3_contrastive":
                layers.add(parts[1] if len(parts) > 1 else "")
    return layers


@pytest.mark.parametrize("layer", list(ALLOWED))
def test_no_module_imports_a_layer_above_its_own(layer):
    modules = sorted((PACKAGE / layer).glob("*.py"))
    assert modules
    wrong = {path.name: imported_layers(path) - ALLOWED[layer] for path in modules}
    assert not {name: layers for name, layers in wrong.items() if layers}


def test_the_check_sees_an_upward_import(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("from sb3_contrastive.crl.crl import ContrastiveRL\nimport sb3_contrastive.zoo.cli\n")
    assert imported_layers(module) == {"crl", "zoo"}
