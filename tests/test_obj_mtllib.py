"""mtllib lines found by byte search (vegbake.io.inputs.mtllib_matches): the regex's matches exactly."""

import random

from vegbake.io.inputs import _MTLLIB, mtllib_matches


def _spans(it):
    return [(m.span(), m.group(1)) for m in it]


def test_the_same_matches_as_the_multiline_pattern_on_edge_cases_and_random_text():
    cases = [b"", b"mtllib", b"mtllib a.mtl", b"  \tmtllib a b.mtl\r\nv 0 0 0\nmtllib c.mtl",
             b"v 1 2 3\n# mtllib no.mtl\nxmtllib no.mtl\n mtllib   \n", b"mtllib mtllib.mtl\nmtllib\tq\n",
             b"\rmtllib r.mtl\n\n\nmtllib last"]
    rng = random.Random(0)
    toks = [b"mtllib", b" ", b"\t", b"\n", b"\r", b"a", b"x.mtl", b"#", b"v 1 2 3", b"mtllib\n"]
    cases += [b"".join(rng.choice(toks) for _ in range(rng.randint(0, 30))) for _ in range(5000)]
    found = 0
    for data in cases:
        want = _spans(_MTLLIB.finditer(data))
        assert _spans(mtllib_matches(data)) == want, data
        found += len(want)
    assert found > 300  # the random texts do hold matches (349 with this seed)
