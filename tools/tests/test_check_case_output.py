"""tools/check_case_output.py measures each doctest case's output and fails past the limit."""

from __future__ import annotations

from pathlib import Path

from tools import check_case_output as cco

RULE = "=" * 79


def case(name: str, lines: int) -> str:
    body = "".join(f"test.cpp:{i}: SUCCESS: CHECK( x ) is correct!\n  values: CHECK( true )\n\n" for i in range(lines))
    return f"{RULE}\n/src/test.cpp:1:\nTEST CASE:  {name}\n\n{body}"


def test_each_case_is_measured_from_its_header_to_the_next() -> None:
    out = ("[doctest] doctest version is 2.4.9\n" + case("small", 2) + case("big, with a comma", 3000)).encode()
    sizes = cco.case_sizes(out)
    assert [n for n, _ in sizes] == ["small", "big, with a comma"]
    assert sum(s for _, s in sizes) == len(out) - len("[doctest] doctest version is 2.4.9\n")
    assert sizes[1][1] > 100_000 > sizes[0][1]


def test_a_case_over_the_limit_fails_the_check(tmp_path: Path) -> None:
    f = tmp_path / "out.txt"
    f.write_text(case("small", 2) + case("big", 3000))
    assert cco.main(["--from-file", str(f), "--max-kb", "100"]) == 1
    assert cco.main(["--from-file", str(f), "--max-kb", "1000"]) == 0
    f.write_text("no cases here\n")
    assert cco.main(["--from-file", str(f)]) == 1  # nothing measured is a failure, not a pass
