"""Circular `extends:` through the real CLI: one line naming the files of the cycle, exit 2, no traceback; a
diamond (two parents sharing a base) is not a cycle."""

from __future__ import annotations

import pytest

from conftest import hilma
from hilma.spec.load import load_document

STAGES = "stages: [{name: s, kind: stand}]\n"

CYCLES = {  # files to write, the file to validate, the files the error must name
    "two_files": ({"a.yaml": "extends: b.yaml\nname: a\n", "b.yaml": "name: b\nextends: a.yaml\n"},
                  "a.yaml", ["a.yaml", "b.yaml"]),
    "self": ({"self.yaml": "extends: self.yaml\nname: s\n"}, "self.yaml", ["self.yaml"]),
    "three_files_list_and_subdir": ({"c.yaml": "extends: [ok.yaml, sub/d.yaml]\nname: c\n",
                                     "ok.yaml": "name: ok\n" + STAGES,
                                     "sub/d.yaml": "extends: ../e.yaml\nname: d\n",
                                     "e.yaml": "extends: c.yaml\nname: e\n"},
                                    "c.yaml", ["c.yaml", "sub/d.yaml", "e.yaml"]),
    "entered_from_outside": ({"top.yaml": "extends: a.yaml\nname: top\n", "a.yaml": "extends: b.yaml\nname: a\n",
                              "b.yaml": "extends: a.yaml\nname: b\n"}, "top.yaml", ["a.yaml", "b.yaml"]),
}


@pytest.mark.parametrize("case", sorted(CYCLES))
def test_circular_extends_is_one_clear_error(write, case):
    files, entry, named = CYCLES[case]
    paths = {name: write(name, text) for name, text in files.items()}
    out = hilma("validate", paths[entry], timeout=120)
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert "Traceback" not in out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    line = lines[0]
    assert "circular extends" in line
    for name in named:
        assert str(paths[name].resolve()) in line, (name, line)
    assert line.split(":")[0].endswith(".yaml")  # it starts with the file where the cycle closes
    # and it is the same HilmaUserError when loaded in process (no RecursionError)
    from hilma.errors import HilmaUserError

    with pytest.raises(HilmaUserError, match="circular extends"):
        load_document(paths[entry])


def test_a_diamond_is_not_a_cycle(write):
    write("base.yaml", "name: base\ndescription: from base\n" + STAGES)
    write("left.yaml", "extends: base.yaml\nname: left\n")
    write("right.yaml", "extends: base.yaml\nname: right\n")
    child = write("child.yaml", "extends: [left.yaml, right.yaml]\nname: child\n")
    data, _ = load_document(child)
    assert data["name"] == "child" and data["description"] == "from base" and data["stages"][0]["name"] == "s"
    out = hilma("validate", child, timeout=120)
    assert out.returncode == 0, out.stderr
