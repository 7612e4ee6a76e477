"""run/mutations stays applicable: every mutation's text occurs exactly once in its file, and
every test it names exists. A refactor that moves the mutated line silently turns a mutation
into a run-time error of run/mutations (four were found stale this way), so it is checked here,
where the refactor's own test run sees it."""
import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _mutations():
    ns = {"__file__": str(ROOT / "run" / "mutations"), "__name__": "mutation_list"}
    exec(compile((ROOT / "run" / "mutations").read_text(), "run/mutations", "exec"), ns)
    return ns["MUTATIONS"]


MUTATIONS = _mutations()


def test_at_least_twenty_distinct_mutations():
    names = [m[0] for m in MUTATIONS]
    assert len(names) >= 20 and len(set(names)) == len(names)


@pytest.mark.parametrize("mutation", MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_mutation_applies_once_and_names_real_tests(mutation):
    name, file, old, new, tests, _what = mutation
    text = (ROOT / file).read_text()
    assert text.count(old) == 1, f"{name}: its text occurs {text.count(old)} times in {file}"
    assert old != new
    for test in tests:
        path, _, rest = test.partition("::")
        assert (ROOT / path).is_file(), f"{name}: no test file {path}"
        if rest:
            func = re.sub(r"\[.*\]$", "", rest)
            defined = {n.name for n in ast.walk(ast.parse((ROOT / path).read_text()))
                       if isinstance(n, ast.FunctionDef)}
            assert func in defined, f"{name}: no test {func} in {path}"
