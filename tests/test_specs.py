"""The command line's specification strings (`jaxhex._cli._specs`)."""

import diffrax

import jaxhex.cli as cli
from jaxhex._cli._specs import solver


def test_every_solver_the_parser_offers_is_mapped():
    assert solver("auto") is None
    for name in cli.SOLVERS[1:]:
        assert isinstance(solver(name), diffrax.AbstractSolver)
        assert type(solver(name)).__name__.lower() == name
