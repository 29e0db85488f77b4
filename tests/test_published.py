"""The paper's printed numbers, typed here a second time from the paper itself, and the one precision check."""
import numpy as np
import pytest

from robo.paper.published import PUBLISHED, agreement, published

# (chapter, key): the number as the paper prints it, read off the paper's text
PRINTED = {
    ("utility", "fig2_random"): -4.712, ("utility", "fig2_optimal"): 18.511,
    ("extension", "table1_B1_pi1"): 18.448, ("extension", "table1_B1_own"): 18.448,
    ("extension", "table1_B1_rand"): -6.060, ("extension", "table1_B2_pi1"): 15.190,
    ("extension", "table1_B2_own"): 18.877, ("extension", "table1_B2_rand"): -4.873,
    ("extension", "table1_B3_pi1"): 3.081, ("extension", "table1_B3_own"): 18.951,
    ("extension", "table1_B3_rand"): -3.678,
    ("extension", "example3_B2_pi2"): 18.877, ("extension", "example3_B2_pi0"): 9.360,
    ("extension", "example3_B2_rand"): -4.873, ("extension", "example3_B0_pi2"): 19.264,
    ("extension", "example3_B0_pi0"): 19.264, ("extension", "example3_B0_rand"): -4.473,
    ("optimal-actions", "table2_B1_pi1"): 18.448, ("optimal-actions", "table2_B1_own"): 18.448,
    ("optimal-actions", "table2_B1_rand"): -6.060, ("optimal-actions", "table2_B2_pi1"): 15.166,
    ("optimal-actions", "table2_B2_own"): 18.877, ("optimal-actions", "table2_B2_rand"): -4.873,
    ("optimal-actions", "table2_B3_pi1"): 3.202, ("optimal-actions", "table2_B3_own"): 18.951,
    ("optimal-actions", "table2_B3_rand"): -3.678,
    ("how-many-blocks", "peak_blocks"): 3,
    ("one-block", "n_worlds"): 64, ("one-block", "utility_min"): 13.584, ("one-block", "utility_max"): 14.873,
    ("one-block", "n_best"): 8, ("one-block", "states_min"): 65, ("one-block", "states_max"): 104,
    ("one-block", "best_states"): 100,
    ("two-block", "n_worlds"): 2016, ("two-block", "symmetry_classes"): 632, ("two-block", "utility_max"): 11.195,
    ("two-block", "utility_min"): 3.404, ("two-block", "states_min"): 51, ("two-block", "states_max"): 143,
    ("two-block", "best_states"): 126, ("two-block", "worst_states"): 60,
}
INTEGERS = {"peak_blocks", "n_worlds", "n_best", "states_min", "states_max", "best_states", "symmetry_classes",
            "worst_states"}


def test_every_printed_number_is_the_paper_s():
    assert {(p.stem, p.key): p.value for p in PUBLISHED} == PRINTED
    assert len(PUBLISHED) == len(PRINTED) == 42


def test_each_number_knows_its_printed_precision():
    for p in PUBLISHED:
        assert p.decimals == (0 if p.key in INTEGERS else 3), p.key


def test_matches_rounds_both_to_the_printed_decimals():
    p = published("utility_max", "one-block")
    assert p.matches(14.8734) and p.matches(14.87349) and not p.matches(14.8736) and not p.matches(14.872)
    states = published("best_states", "one-block")
    assert states.matches(100.4) and not states.matches(99)
    assert list(p.matches(np.array([14.873, 14.874]))) == [True, False]
    assert p.residual(14.875) == pytest.approx(2.0) and p.printed == "14.873"


def test_a_key_of_two_chapters_needs_its_chapter():
    with pytest.raises(ValueError, match="several chapters"):
        published("utility_max")
    with pytest.raises(ValueError, match="no published number has key 'nope'"):
        published("nope")
    assert published("n_best").stem == "one-block"


def test_agreement_names_what_is_as_printed_and_what_is_not():
    assert agreement({"example3_B0_pi0": 19.2642, "example3_B0_rand": -4.4733}) == \
        "as printed: the π0* in B0 (empty world) (19.264) and the V(π0_rand) in B0 (empty world) (-4.473)"
    mixed = agreement({"states_min": 51.2, "utility_max": 11.1956}, "two-block")
    assert mixed == ("as printed: the fewest states (51); "
                     "not as printed: the utility of the best world (11.195; ours 11.196)")
