"""Every registered method is named where the command line lists them."""

from typer.testing import CliRunner

from zsip import cli
from zsip.baselines.methods import METHODS


def test_the_help_names_every_registered_method():
    names = {n.strip() for n in cli.METHOD_NAMES.split(",")}
    assert names == set(METHODS), (sorted(set(METHODS) - names), sorted(names - set(METHODS)))
    out = CliRunner().invoke(cli.app, ["bench", "--help"], terminal_width=400, env={"COLUMNS": "400"}).output
    text = " ".join(out.split())
    for name in METHODS:
        assert name in text, name
