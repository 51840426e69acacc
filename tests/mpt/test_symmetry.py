"""mpt.symmetry: signed permutations, maps between mpQPs, orbits, fundamental domains.

Problems with a known group (two identical axes with a shared slack: the dihedral group of
order 8; one axis changed: its sign flips only), the seed family (the orbits {1}, {2..5},
{6..9} with stabilisers of 16, 2 and 2 elements), and a copy perturbed by 1e-9 (not symmetric).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mpt import MPQP, Tolerances
from mpt import table_contract as contract
from mpt.symmetry import (
    Block, FundamentalDomain, ProblemMap, SignedPermutation, SymmetryError, block_maps, find_maps, find_orbits, map_error,
)  # fmt: skip
from uqh_empc import seed_config
from uqh_empc.mpc import condense

SEED = 11
AXES = (Block((0, 1), (0,)), Block((2, 3), (1,)))
"""Two axes of two parameters and one decision each (the slack, decision 2, is in no block)."""


def two_axes(h2: float = 2.0) -> MPQP:
    """Two double-integrator-like axes sharing one slack: soft rows ``+-z_a - eps <= 1 +- s theta_a``,
    hard rows ``|z_a| <= 2``, ``eps >= 0``; axis 2's weight ``h2`` (2.0: the same as axis 1)."""
    H = np.diag([2.0, h2, 1e3])
    F = np.array([[1.0, 0.5, 0, 0], [0, 0, 1.0, 0.5], [0, 0, 0, 0]])
    G, w, S = [], [], []
    for a in range(2):
        for sign in (1.0, -1.0):
            row = np.zeros(3)
            row[a], row[2] = sign, -1.0
            s = np.zeros(4)
            s[2 * a] = sign * 0.3
            G.append(row), w.append(1.0), S.append(s)
            row = np.zeros(3)
            row[a] = sign
            G.append(row), w.append(2.0), S.append(np.zeros(4))
    G.append([0, 0, -1.0]), w.append(0.0), S.append(np.zeros(4))
    return MPQP(H, np.zeros(3), F, np.array(G), np.array(w), np.array(S), -np.ones(4), np.ones(4))


def image(problem: MPQP, mapping: ProblemMap) -> MPQP:
    """``problem`` mapped by ``mapping`` (its rows in the source's order)."""
    P, T = mapping.z.matrix(), mapping.theta.matrix()
    lo, hi = T @ problem.theta_lo, T @ problem.theta_hi
    return MPQP(P @ problem.H @ P.T, P @ problem.f, P @ problem.F @ T.T, problem.G @ P.T, problem.w,
                problem.S @ T.T, np.minimum(lo, hi), np.maximum(lo, hi))  # fmt: skip


# -- signed permutations ----------------------------------------------------------------------


def test_signed_permutations_act_exactly_and_compose():
    rng = np.random.default_rng(SEED)
    g = SignedPermutation([2, 0, 1], [1, -1, -1])
    h = SignedPermutation([1, 2, 0], [-1, 1, -1])
    x = rng.standard_normal((5, 3))
    assert np.array_equal(g.apply(x), x @ g.matrix().T)
    assert np.array_equal(g.inverse().apply(g.apply(x)), x) and g.inverse().compose(g).is_identity
    assert np.array_equal(g.compose(h).apply(x), g.apply(h.apply(x)))
    assert SignedPermutation.from_record(g.record()) == g and hash(g) == hash(SignedPermutation([2, 0, 1], [1, -1, -1]))
    with pytest.raises(SymmetryError, match="perm must be a permutation"):
        SignedPermutation([0, 0, 1], [1, 1, 1])
    with pytest.raises(SymmetryError, match="sign must hold only -1 and \\+1"):
        SignedPermutation([0, 1], [1, 2])
    with pytest.raises(SymmetryError, match="last axis"):
        g.apply(np.zeros(4))
    with pytest.raises(SymmetryError, match="Block.parameters"):
        Block((), (0,))


def test_block_maps_permute_blocks_of_one_shape_and_flip_signs():
    maps = block_maps(AXES, 4, 3)
    assert len(maps) == 2 * 4  # two orders of the two axes, four sign patterns
    assert maps[0][0].is_identity and maps[0][1].is_identity
    assert all(T.perm[2] in (2, 0) and P.perm[2] == 2 and P.sign[2] == 1 for T, P in maps)  # eps stays
    with pytest.raises(SymmetryError, match="appears in two blocks"):
        block_maps((Block((0, 1)), Block((1, 2))), 4, 3)
    with pytest.raises(SymmetryError, match="out of range"):
        block_maps((Block((0, 9)),), 4, 3)


# -- a problem with a known group ---------------------------------------------------------------


def test_two_identical_axes_have_the_dihedral_group():
    p = two_axes()
    own = find_maps(p, p, AXES)
    assert len(own) == 8 and own[0].is_identity
    for m in own:
        assert map_error(p, p, m) <= Tolerances().image
    orbits = find_orbits([p], AXES)
    assert orbits.representatives == (0,) and len(orbits.stabiliser[0]) == 8


def test_a_changed_axis_keeps_only_the_sign_flips():
    p = two_axes(h2=3.0)
    own = find_maps(p, p, AXES)
    assert len(own) == 4 and all(np.array_equal(m.theta.perm, np.arange(4)) for m in own)


def test_an_image_joins_the_orbit_with_the_map_that_made_it():
    p = two_axes(h2=3.0)
    flip = next(m for m in find_maps(two_axes(), two_axes(), AXES) if not np.array_equal(m.theta.perm, np.arange(4)))
    q = image(p, flip)  # axes swapped (and maybe flipped): another problem of the family
    orbits = find_orbits([p, q], AXES)
    assert orbits.representative == (0, 0)
    assert map_error(p, q, orbits.element[1]) <= Tolerances().image
    # the map carries the solution: z*_q(T theta) = P z*_p(theta), checked at a point
    from mpt.oracle import QPOracle

    theta = np.array([0.7, -0.2, 0.4, 0.9])
    m = orbits.element[1]
    zp = QPOracle(p, "daqp").solve(theta).z
    zq = QPOracle(q, "daqp").solve(m.theta.apply(theta)).z
    assert np.max(np.abs(zq - m.z.apply(zp))) <= 1e-9


def test_a_copy_perturbed_by_1e_9_is_not_an_image():
    p = two_axes()
    for name in ("H", "F", "G", "S", "w"):
        a = getattr(p, name).copy()
        i = np.unravel_index(np.argmax(np.abs(a)), a.shape)
        a[i] *= 1 + 1e-9
        if name == "H":
            a = 0.5 * (a + a.T)
        fields = {k: getattr(p, k) for k in ("H", "f", "F", "G", "w", "S", "theta_lo", "theta_hi")}
        q = MPQP(**{**fields, name: a})
        assert find_maps(p, q, AXES) == [], name
        assert find_maps(p, q, AXES, Tolerances(image=1e-8)) != [], name  # a looser tolerance accepts it


# -- the seed family ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seed_family():
    config = seed_config()
    problems, layouts = zip(*(condense(config, "attitude", j) for j in range(1, 10)))
    return problems, layouts[0].axis_blocks()


def test_the_seed_attitude_modes_form_three_orbits(seed_family):
    problems, blocks = seed_family
    orbits = find_orbits(problems, blocks)
    assert orbits.representative == (0, 1, 1, 1, 1, 5, 5, 5, 5)
    # mode 1: every element; an edge and a corner mode: the identity and one more (the edge mode's
    # roll flip maps its QP to itself but its rate cell onto the opposite one)
    assert {r: len(s) for r, s in orbits.stabiliser.items()} == {0: 16, 1: 2, 5: 2}
    assert max(orbits.errors) <= 2e-13  # rounding differences of the condensing (column-relative)
    for i, m in enumerate(orbits.element):
        assert map_error(problems[orbits.representative[i]], problems[i], m) <= Tolerances().image
        assert set(m.z.perm[:3].tolist()) == {0, 1, 2}  # the first move's components stay together
    corner = next(m for m in orbits.stabiliser[5] if not m.is_identity)
    assert corner.theta.perm[0] == 2 and corner.theta.perm[2] == 0 and np.all(corner.theta.sign[4:6] == -1)


def test_the_seed_family_perturbed_by_1e_9_breaks_its_orbit(seed_family):
    problems, blocks = seed_family
    p = problems[2]
    H = p.H.copy()
    H[0, 0] *= 1 + 1e-9
    fields = {k: getattr(p, k) for k in ("f", "F", "G", "w", "S", "theta_lo", "theta_hi")}
    perturbed = MPQP(H=H, **fields)
    assert find_maps(problems[1], perturbed, blocks) == []


# -- fundamental domains ------------------------------------------------------------------------


def dihedral(n: int = 3) -> tuple[SignedPermutation, ...]:
    """Swaps and sign flips of coordinates 0 and 1 (8 elements), the identity first."""
    out = []
    for perm in itertools.permutations((0, 1)):
        for signs in itertools.product((1, -1), repeat=2):
            out.append(SignedPermutation([*perm, *range(2, n)], [*signs, *([1] * (n - 2))]))
    return tuple(sorted(out, key=lambda g: not g.is_identity))


def test_every_point_is_mapped_into_the_domain_by_the_contract_rule():
    rng = np.random.default_rng(SEED)
    domain = FundamentalDomain(dihedral(), (0, 1))
    t = rng.standard_normal((2000, 3))
    t[::7, 1] = t[::7, 0]  # ties
    t[::11, 0] = 0.0
    mapped, index = domain.canonical(t)
    assert np.all(domain.canonical_element(mapped) == 0)  # already the largest image: exact comparisons
    assert np.max(domain.halfspaces @ mapped.T) <= 1e-15  # inside the cone (its rows: rounded unit vectors)
    perms = np.array([g.perm for g in domain.elements])
    signs = np.array([g.sign for g in domain.elements])
    scalar = [contract.canonical_element(x, domain.keys, perms, signs) for x in t]
    assert np.array_equal(index, scalar)
    assert np.array_equal(contract.apply_elements(t, index, perms, signs), mapped)
    assert np.array_equal(contract.invert_elements(mapped, index, perms, signs), t)


def test_a_domain_needs_a_group_and_keys_every_element_moves():
    with pytest.raises(SymmetryError, match="closed under composition"):
        FundamentalDomain(dihedral()[:3], (0, 1))
    with pytest.raises(SymmetryError, match="moves none of the key"):
        FundamentalDomain(dihedral(), (2,))
    with pytest.raises(SymmetryError, match="identity first"):
        FundamentalDomain(dihedral()[::-1], (0, 1))
