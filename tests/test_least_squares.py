"""The least-squares core: the statistical stopping rule on exact cost sequences."""

import jax.numpy as jnp

from jaxhex._least_squares import Convergence, track


def _run_rule(costs, accepted):
    """Feed iterations (cost, accepted?) to the rule; return the 1-based stop index."""
    conv, n_acc = Convergence.empty(), 0
    for k, (cost, acc) in enumerate(zip(costs, accepted), start=1):
        n_acc += int(acc)
        conv, stop = track(conv, jnp.asarray(cost), jnp.asarray(n_acc), k)
        if bool(stop):
            return k
    return None


def test_stopping_rule_statistical():
    # Accepted steps lowering ½χ² by 10, then by 1e-4: stops once three accepted steps
    # together lower it by less than 1e-3 (the fourth small-step iteration).
    costs = [1000.0, 990.0, 980.0, 970.0] + [970.0 - 1e-4 * i for i in range(1, 10)]
    assert _run_rule(costs, [True] * len(costs)) == 7
    # Three steps lowering it by 4e-4 each (1.2e-3 together) are not converged yet.
    costs = [1000.0, 990.0] + [990.0 - 4e-4 * i for i in range(1, 4)] + [900.0]
    assert _run_rule(costs, [True] * len(costs)) is None


def test_stopping_rule_flat_cost():
    # Two accepted steps, then rejected trials at an unchanged cost: the first counted
    # iteration is k = 2, so six flat counted iterations end at k = 7.
    costs = [500.0, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0]
    accepted = [True, True, False, False, False, False, False, False]
    assert _run_rule(costs, accepted) == 7
    # A cost moving by more than 1e-3 within the last six does not stop: the 399.99 at
    # k = 4 leaves the window only at k = 10.
    costs = [500.0, 400.0, 400.0, 399.99, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0]
    assert _run_rule(costs, accepted + [False] * 3) == 10
