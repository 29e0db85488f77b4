"""What the READMEs and the Makefile say of how long things take and how large the families are, and the mutation
record, against the records."""
import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MUTATION = REPO / "tests" / "mutation"


def test_the_length_of_make_benchmark_is_stated_once_from_its_record():
    machine = json.loads((REPO / "benchmarks" / "results" / "machine.json").read_text())
    runs = machine["runs"]
    bench = (REPO / "benchmarks" / "README.md").read_text()
    stated = re.findall(r"(\d+) minutes", bench)
    assert stated and set(stated) == {str(round(sum(r["seconds"] for r in runs.values()) / 60))}
    assert f"is {round(runs['project']['seconds'] / 60)} of them" in bench
    # the README and the Makefile refer to it instead of giving a length of their own
    readme, makefile = (REPO / "README.md").read_text(), (REPO / "Makefile").read_text()
    assert "hour" not in readme + makefile + bench and not re.search(r"minutes?\b", makefile)
    assert "benchmarks/README.md" in readme and "how long they take: benchmarks/README.md" in makefile


def test_the_mutation_record_catches_nine_in_ten_and_lists_each_survivor_once_as_equivalent_or_alive():
    record = json.loads((MUTATION / "results.json").read_text())
    caught = record["killed"] + record["timeout"] + record["segfault"]
    counts = caught + record["survived"] + record["untested"] + sum(record["other"].values())
    assert counts == record["total"] == sum(m["total"] for m in record["by_module"].values())
    assert record["fresh"] and record["caught"] == caught
    assert record["caught"] >= 0.9 * record["total"]  # untested mutants count as alive
    # equivalents.md: an intro without list items, then the sections Equivalent and (if any remain) Alive
    intro, *parts = re.split(r"^## ", (MUTATION / "equivalents.md").read_text(), flags=re.M)
    sections = {part.split("\n", 1)[0].strip(): re.findall(r"^- `([^`]+)`", part, re.M) for part in parts}
    assert not re.search(r"^- `", intro, re.M) and len(sections) == len(parts)
    assert "Equivalent" in sections and set(sections) <= {"Equivalent", "Alive"}
    listed = [n for names in sections.values() for n in names]
    assert len(listed) == len(set(listed)) and sorted(listed) == record["survivors"]  # each survivor once
    assert record["equivalent_listed"] == len(sections["Equivalent"])
    assert record["alive_listed"] == len(sections.get("Alive", []))
    assert record["survivors_not_listed"] == record["listed_not_surviving"] == record["listed_twice"] == []
    assert record["listed_outside_sections"] == []
    baseline = json.loads((MUTATION / "baseline.json").read_text())
    assert baseline["total"] == record["total"] and baseline["caught"] < record["caught"]


def test_the_sizes_of_the_families_are_those_the_families_have():
    from robo.blockworld.families import parse_family
    from robo.paper import three_block
    names = ("one-block", "two-block", "three-block")
    sizes = [len(parse_family(name)) for name in names]
    found = re.search(r"Families: `one-block` \(([\d,]+) worlds\), `two-block` \(([\d,]+)\), `three-block` "
                      r"\(([\d,]+)\)", (REPO / "README.md").read_text())
    assert found, "the README's list of families"
    assert [int(n.replace(",", "")) for n in found.groups()] == sizes
    record = json.loads((REPO / "robo" / "data" / "three_block_full_run.json").read_text())
    assert record["n_worlds"] == sizes[2] and f"all {sizes[2]:,} worlds" in three_block.ABOUT == record["about"]
