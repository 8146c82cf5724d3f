"""Section 5 interfaces (helper-60's audit): a reused interpolator must be the one of the
points and degree given; a Gram matrix singular to working precision is refused whichever
factorisation succeeds; fewer nodes than the dimension give no weights; given weights are
checked against the degree they claim; JSON output is strict (no NaN / Infinity)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sphcvt._io import finite_json, json_text
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.interp import Interpolator
from sphcvt.interp.analysis import analyze_points
from sphcvt.interp.lebesgue import lebesgue_constant, lebesgue_function
from sphcvt.quadrature import Quadrature, interpolatory_weights
from sphcvt.sphere.pointsets import fibonacci


def _two_sets():
    a = fibonacci(25)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    b = fibonacci(25) @ np.array([[1, 0, 0], [0, 0.6, -0.8], [0, 0.8, 0.6]]).T @ rot.T
    return a, b


def test_a_reused_interpolator_must_be_of_these_points_and_degree():
    a, b = _two_sets()
    ip_a = Interpolator(a, 4)
    # each had returned A's answer for B's points (Lambda 7.44 for a set whose own is larger)
    with pytest.raises(InputError, match="other nodes"):
        lebesgue_constant(b, 4, samples=500, refine=False, interpolator=ip_a)
    with pytest.raises(InputError, match="other nodes"):
        interpolatory_weights(b, 4, interpolator=ip_a)
    with pytest.raises(InputError, match="degree 4, not 9"):
        interpolatory_weights(None, 9, interpolator=ip_a)
    with pytest.raises(InputError, match="degree 4, not 7"):
        lebesgue_function(b, 7, fibonacci(10), interpolator=ip_a)
    # its own points (any row scale: they are unit vectors) are fine, and agree with a new one
    w = interpolatory_weights(3.0 * a, 4, interpolator=ip_a)
    np.testing.assert_allclose(w, interpolatory_weights(a, 4), rtol=1e-12)
    assert w.sum() == pytest.approx(4 * math.pi, rel=1e-13)


def test_a_gram_matrix_singular_to_working_precision_is_refused_after_cholesky():
    # 9 nodes at degree 2, one of them 1e-9 from another: Cholesky exists (rcond 2.8e-17 < eps)
    # and the weights had come back 99.99 % wrong with only a warning
    x = fibonacci(9)
    p = np.vstack([x[:8], x[0] + [0.0, 1e-9, 0.0]])
    p /= np.linalg.norm(p, axis=1)[:, None]
    with pytest.raises(DegenerateInputError, match="singular to working precision"):
        Interpolator(p, 2)
    with pytest.raises(DegenerateInputError):
        interpolatory_weights(p, 2)
    # 1e-4 apart it is ill-conditioned but solvable: a warning, and the weights sum to 4 pi
    q = np.vstack([x[:8], x[0] + [0.0, 1e-4, 0.0]])
    q /= np.linalg.norm(q, axis=1)[:, None]
    with pytest.warns(Warning, match="cond"):
        w = interpolatory_weights(q, 2, cond_warn=1e3)
    assert w.sum() == pytest.approx(4 * math.pi, rel=1e-6)


def test_fewer_nodes_than_the_dimension_give_no_weights():
    out = analyze_points(fibonacci(9), 3, samples=2000, refine=False)
    # w_sum had been 11.40 (not 4 pi) with no warning
    assert out["minimum_norm"] is True
    assert out["w_sum"] is None and out["w_min"] is None and out["weights_positive"] is None
    assert out["lebesgue_sampled"] >= 1.0
    full = analyze_points(fibonacci(16), 3, samples=2000, refine=False)
    assert full["minimum_norm"] is False and full["w_sum"] == pytest.approx(4 * math.pi)


def test_given_weights_are_checked_against_their_degree():
    x = fibonacci(16)
    w = interpolatory_weights(x, 3)
    assert Quadrature(x, w, degree=3).degree == 3
    assert Quadrature(x, np.ones(16)).degree is None        # no degree claimed: not checked
    with pytest.raises(InputError, match="not exact for degree 7"):
        Quadrature(x, np.ones(16), degree=7)
    with pytest.raises(InputError, match="not exact for degree 4"):
        Quadrature(x, w, degree=4)                          # exact for 3 only


def test_sample_and_flag_arguments_are_named():
    x = fibonacci(16)
    for bad in (2.5, True, "many"):
        with pytest.raises(TypeError, match="samples must be an int"):
            lebesgue_constant(x, 3, samples=bad)
    with pytest.raises((TypeError, InputError), match="refine"):
        lebesgue_constant(x, 3, samples=100, refine="no")


def test_json_is_strict():
    doc = {"a": float("nan"), "b": [np.inf, 1.5, np.float64(-np.inf)],
           "c": np.array([1.0, np.nan]), "d": np.float32(2.0), "e": None}
    text = json_text(doc)
    assert json.loads(text) == {"a": None, "b": [None, 1.5, None], "c": [1.0, None],
                                "d": 2.0, "e": None}
    assert "NaN" not in text and "Infinity" not in text
    assert finite_json((1.0, float("inf"))) == [1.0, None]


def test_analyze_cli_names_its_arguments(tmp_path):
    p = tmp_path / "fib16.npy"
    np.save(p, fibonacci(16))
    r = subprocess.run([sys.executable, "-m", "sphcvt", "analyze", str(p), "--degree", "2"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--degree 2" in r.stderr and "POINTS has k = 16" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
