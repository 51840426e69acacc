"""Validation at the boundary: MPQP, Tolerances, SolverSettings, solve_mpqp and check_partition arguments.

Every bad input must raise a builtin-derived error (ValueError / TypeError)
whose message names the offending argument (and, for shapes, both shapes).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import mpt
from mpt import MPQP, SolverSettings, Tolerances

N_Z, M, N_TH = 2, 3, 2


def _valid() -> dict:
    return dict(
        H=np.array([[2.0, 0.5], [0.5, 1.0]]),
        f=np.array([0.1, -0.2]),
        F=np.array([[1.0, 0.0], [0.0, 1.0]]),
        G=np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]]),
        w=np.array([1.0, 1.0, 1.0]),
        S=np.array([[0.1, 0.0], [0.0, 0.1], [0.0, 0.0]]),
        theta_lo=np.array([-1.0, -2.0]),
        theta_hi=np.array([1.0, 2.0]),
    )


def _make(**changes) -> MPQP:
    args = _valid()
    args.update(changes)
    return MPQP(**args)


def test_valid_problem_properties():
    p = _make()
    assert (p.n_z, p.n_constraints, p.n_theta) == (N_Z, M, N_TH)
    theta = np.array([0.3, -0.4])
    z = np.array([0.2, 0.1])
    assert p.objective(z, theta) == pytest.approx(0.5 * z @ p.H @ z + (p.f + p.F @ theta) @ z)
    np.testing.assert_allclose(p.constraint_slack(z, theta), p.w + p.S @ theta - p.G @ z)


def test_arrays_are_read_only_copies_and_problem_is_frozen():
    args = _valid()
    p = MPQP(**args)
    for name in ("H", "f", "F", "G", "w", "S", "theta_lo", "theta_hi"):
        value = getattr(p, name)
        assert isinstance(value, np.ndarray) and value.dtype == np.float64, name
        assert not value.flags.writeable, name
        with pytest.raises(ValueError):
            value[(0,) * value.ndim] = 42.0
    args["H"][0, 0] = 100.0  # the caller's array is not shared
    assert p.H[0, 0] == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.H = np.eye(2)  # type: ignore[misc]


def test_list_input_and_vector_forms_are_accepted():
    p = MPQP(H=[[1.0, 0.0], [0.0, 1.0]], f=[0.0, 0.0], F=[[1.0], [0.0]], G=[[1.0, 0.0]], w=[1.0], S=[[0.5]],
             theta_lo=[-1.0], theta_hi=[1.0])  # fmt: skip
    assert (p.n_z, p.n_constraints, p.n_theta) == (2, 1, 1)
    # a (n, 1) column where a vector is expected, a 0-d value for a length-1 vector,
    # a 1-d F / S when there is one parameter
    q = MPQP(H=np.eye(2), f=np.zeros((2, 1)), F=np.array([1.0, 0.0]), G=np.eye(2), w=np.ones((2, 1)),
             S=np.array([0.5, 0.5]), theta_lo=-1.0, theta_hi=1.0)  # fmt: skip
    assert q.f.shape == (2,) and q.F.shape == (2, 1) and q.S.shape == (2, 1) and q.theta_lo.shape == (1,)


def test_no_constraints_is_valid():
    p = _make(G=np.zeros((0, 2)), w=np.zeros(0), S=np.zeros((0, 2)))
    assert p.n_constraints == 0
    assert p.S.shape == (0, 2)


def test_tiny_asymmetry_is_symmetrised():
    H = np.array([[2.0, 0.5], [0.5 + 1e-14, 1.0]])
    p = _make(H=H)
    np.testing.assert_array_equal(p.H, p.H.T)


@pytest.mark.parametrize(
    "name, value, expected, got",
    [
        ("H", np.eye(3)[:2], (2, 2), (2, 3)),
        ("f", np.zeros(3), (2,), (3,)),
        ("F", np.zeros((3, 2)), (2, 2), (3, 2)),
        ("F", np.zeros((2, 3)), (2, 2), (2, 3)),
        ("G", np.zeros((3, 3)), (3, 2), (3, 3)),
        ("w", np.zeros(4), (3,), (4,)),
        ("S", np.zeros((3, 1)), (3, 2), (3, 1)),
        ("S", np.zeros((2, 2)), (3, 2), (2, 2)),
        ("theta_hi", np.zeros(3), (2,), (3,)),
    ],
)
def test_wrong_shape_names_argument_and_shapes(name, value, expected, got):
    with pytest.raises(ValueError) as info:
        _make(**{name: value})
    msg = str(info.value)
    assert msg.startswith(name + " "), msg
    assert str(expected) in msg and str(got) in msg, msg


def test_w_shape_mismatch_with_g_rows():
    with pytest.raises(ValueError, match=r"^w must have shape \(0,\); got \(1,\)"):
        _make(G=np.zeros((0, 2)), w=np.ones(1), S=np.zeros((0, 2)))


@pytest.mark.parametrize(
    "name, value",
    [("H", np.zeros(2)), ("H", np.zeros((2, 2, 1))), ("f", np.zeros((2, 2))), ("G", np.zeros(2)), ("theta_lo", np.zeros((2, 2)))],
)
def test_wrong_ndim_names_argument(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must be a \d-d array; got shape"):
        _make(**{name: value})


@pytest.mark.parametrize("name", ["H", "f", "F", "G", "w", "S", "theta_lo", "theta_hi"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_entry_names_argument(name, bad):
    args = _valid()
    value = np.array(args[name], dtype=float)
    value[(0,) * value.ndim] = bad
    if name == "H":  # keep it symmetric so that finiteness is what fails
        value = value.copy()
    args[name] = value
    with pytest.raises(ValueError, match=rf"^{name} must be finite"):
        MPQP(**args)


def test_unbounded_box_is_rejected():
    with pytest.raises(ValueError, match=r"^theta_hi must be finite"):
        _make(theta_hi=np.array([np.inf, 1.0]))
    with pytest.raises(ValueError, match=r"^theta_lo must be finite"):
        _make(theta_lo=np.array([-1.0, -np.inf]))


def test_asymmetric_hessian():
    with pytest.raises(ValueError, match=r"^H must be symmetric"):
        _make(H=np.array([[2.0, 0.5], [0.4, 1.0]]))


@pytest.mark.parametrize(
    "H",
    [np.diag([1.0, -1.0]), np.diag([1.0, 0.0]), np.zeros((2, 2)), -np.eye(2), np.array([[1.0, 2.0], [2.0, 1.0]])],
    ids=["indefinite", "singular", "zero", "negative", "indefinite-offdiag"],
)
def test_not_positive_definite_hessian(H):
    with pytest.raises(ValueError, match=r"^H must be positive definite"):
        _make(H=H)


def test_empty_box_lo_above_hi_names_component():
    with pytest.raises(ValueError, match=r"theta_lo must not exceed theta_hi; component 1"):
        _make(theta_lo=np.array([-1.0, 3.0]), theta_hi=np.array([1.0, 2.0]))


def test_equal_bounds_fix_a_parameter():
    p = _make(theta_lo=np.array([-1.0, 0.5]), theta_hi=np.array([1.0, 0.5]))
    assert p.n_theta == 2


@pytest.mark.parametrize(
    "name, value",
    [("H", "not an array"), ("f", {"a": 1.0}), ("G", [[1.0, "x"], [0.0, 1.0], [1.0, 1.0]]), ("theta_lo", object())],
)
def test_non_array_input_is_type_error_naming_argument(name, value):
    with pytest.raises(TypeError, match=rf"^{name} must be a real array"):
        _make(**{name: value})


@pytest.mark.parametrize("name", ["H", "f", "G", "theta_lo"])
def test_none_is_rejected_naming_argument(name):
    with pytest.raises((TypeError, ValueError), match=rf"^{name} "):
        _make(**{name: None})


def test_complex_input_is_type_error():
    with pytest.raises(TypeError, match=r"^H must be a real array"):
        _make(H=np.eye(2) + 1j * np.array([[0.0, 1.0], [-1.0, 0.0]]))


def test_empty_dimensions_rejected():
    with pytest.raises(ValueError, match=r"^H must have at least one decision variable"):
        _make(H=np.zeros((0, 0)), f=np.zeros(0), F=np.zeros((0, 2)), G=np.zeros((3, 0)))
    with pytest.raises(ValueError, match=r"^theta_lo must have at least one parameter"):
        _make(theta_lo=np.zeros(0), theta_hi=np.zeros(0), F=np.zeros((2, 0)), S=np.zeros((3, 0)))


def test_tolerances_argument_must_be_tolerances():
    with pytest.raises(TypeError, match=r"^tolerances must be a Tolerances"):
        _make(tolerances={"kkt": 1e-7})


def test_problem_level_symmetry_tolerance_is_used():
    H = np.array([[2.0, 0.5], [0.5 + 1e-6, 1.0]])
    with pytest.raises(ValueError, match=r"^H must be symmetric"):
        _make(H=H)
    p = _make(H=H, tolerances=Tolerances(symmetry=1e-5))
    np.testing.assert_array_equal(p.H, p.H.T)


# ---------------------------------------------------------------------------
# Tolerances
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("value", [-1e-9, 1.0, 2.0, np.nan, np.inf])
def test_tolerances_out_of_range(value):
    with pytest.raises(ValueError, match=r"^Tolerances\.kkt must lie in \[0, 1\)"):
        Tolerances(kkt=value)


@pytest.mark.parametrize("value", ["1e-7", None, True, [1e-7]])
def test_tolerances_wrong_type(value):
    with pytest.raises(TypeError, match=r"^Tolerances\.facet must be a float"):
        Tolerances(facet=value)


def test_tolerances_as_dict_round_trip():
    t = Tolerances(facet=1e-9)
    assert Tolerances(**t.as_dict()) == t
    assert isinstance(Tolerances(kkt=0).kkt, float)


# ---------------------------------------------------------------------------
# SolverSettings
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, value, exc",
    [
        ("strategy", "greedy", ValueError),
        ("strategy", None, ValueError),
        ("chunk_size", 0, ValueError),
        ("chunk_size", -3, ValueError),
        ("chunk_size", 2.5, ValueError),
        ("chunk_size", True, ValueError),
        ("task_size", 0, ValueError),
        ("max_lp_iterations", 0, ValueError),
        ("initial_attempts", 0, ValueError),
        ("max_regions", 0, ValueError),
        ("max_regions", -1, ValueError),
        ("max_regions", 2.5, ValueError),
        ("time_limit", 0.0, ValueError),
        ("time_limit", -1.0, ValueError),
        ("time_limit", float("nan"), ValueError),
        ("tolerances", {"kkt": 1e-7}, TypeError),
        ("progress", "print", TypeError),
        ("max_regions", True, ValueError),
        ("time_limit", True, ValueError),
        ("time_limit", "soon", ValueError),
        ("time_limit", float("inf"), ValueError),
        ("seed", "x", ValueError),
        ("seed", -1, ValueError),
        ("coverage_repair", "no", ValueError),
    ],
)
def test_settings_bad_value_names_field(name, value, exc):
    with pytest.raises(exc, match=rf"^{name} "):
        SolverSettings(**{name: value})


def test_settings_defaults_and_frozen():
    s = SolverSettings()
    assert s.strategy == "facet" and s.max_regions is None and s.time_limit is None
    assert isinstance(s.tolerances, Tolerances)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.strategy = "combinatorial"  # type: ignore[misc]
    record = s.record()
    assert record["tolerances"] == Tolerances().as_dict()
    assert "progress" not in record


def test_settings_from_dict():
    s = SolverSettings.from_dict({"strategy": "combinatorial", "max_regions": 7, "tolerances": {"facet": 1e-9}})
    assert s.strategy == "combinatorial" and s.max_regions == 7
    assert s.tolerances == Tolerances(facet=1e-9)
    assert SolverSettings.from_dict({}) == SolverSettings()


def test_settings_from_dict_unknown_keys_are_listed():
    with pytest.raises(ValueError, match=re.escape("unknown solver setting(s) ['bogus', 'maxregions']")):
        SolverSettings.from_dict({"maxregions": 3, "bogus": 1, "strategy": "facet"})


def test_settings_from_dict_unknown_tolerance_key():
    with pytest.raises((TypeError, ValueError), match="bogus"):
        SolverSettings.from_dict({"tolerances": {"bogus": 1e-3}})


def test_settings_from_dict_bad_value_propagates():
    with pytest.raises(ValueError, match=r"^chunk_size"):
        SolverSettings.from_dict({"chunk_size": 0})
    with pytest.raises(ValueError, match=r"^Tolerances\.kkt"):
        SolverSettings.from_dict({"tolerances": {"kkt": 5.0}})


# ---------------------------------------------------------------------------
# solve_mpqp / check_partition arguments
# ---------------------------------------------------------------------------
def test_solve_rejects_non_problem_and_bad_settings():
    with pytest.raises(TypeError, match=r"^problem must be an mpt.MPQP"):
        mpt.solve_mpqp(_valid())  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^settings must be an mpt.SolverSettings"):
        mpt.solve_mpqp(_make(), settings={"strategy": "facet"})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^executor must be"):
        mpt.solve_mpqp(_make(), executor=object())  # type: ignore[arg-type]


def test_solve_rejects_fully_fixed_box():
    p = _make(theta_lo=np.array([0.5, 0.5]), theta_hi=np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match=r"theta_lo equals theta_hi for every parameter"):
        mpt.solve_mpqp(p)


def test_check_partition_argument_errors():
    p = _make()
    part = mpt.solve_mpqp(p)
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match=r"^problem must be"):
        mpt.check_partition(None, part, 10, rng)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^partition must be"):
        mpt.check_partition(p, None, 10, rng)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^rng must be a numpy.random.Generator"):
        mpt.check_partition(p, part, 10, 0)  # type: ignore[arg-type]
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match=r"^n_samples must be"):
            mpt.check_partition(p, part, bad, rng)
    with pytest.raises(ValueError, match=r"method must be one of"):
        mpt.check_partition(p, part, 10, rng, oracle="gurobi")


def test_oracle_argument_errors():
    p = _make()
    qp = mpt.QPOracle(p, "daqp")
    with pytest.raises(ValueError, match=r"theta must have shape \(2,\)"):
        qp.solve(np.zeros(3))
    with pytest.raises(ValueError, match=r"theta must be finite"):
        qp.solve(np.array([np.nan, 0.0]))
