"""The evidence for the default readings: scoring combinations against the printed numbers."""
from robo.interpretations import DEFAULTS, TARGETS, combinations, matches, measure, score


def test_every_combination_is_listed_once_defaults_first():
    combos = combinations()
    assert combos[0] == DEFAULTS
    assert len(combos) == len({tuple(c.values()) for c in combos}) == 2 * 2 * 2 * 3 * 2 * 2 * 2


def test_default_reading_matches_all_ten_numbers():
    values = measure(DEFAULTS)
    assert all(matches(t, values[t.key]) for t in TARGETS)


def test_literal_reading_does_not():
    literal = {**DEFAULTS, "states": "all", "inequalities": "literal"}
    table = score([DEFAULTS, literal])
    assert list(table.matches) == [len(TARGETS), table.matches.iloc[1]] and table.matches.iloc[1] < len(TARGETS)
    row = table[~table.default].iloc[0]
    assert round(row.empty_optimal, 2) == 19.75 and round(row.empty_random, 2) == -4.96
