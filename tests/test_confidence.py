"""The confidence figure of a map: its rule, and where users read it (result, --json, summary)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import sfop
from sfop.ranking import Confidence, ContestSettings, Ranking
from sfop_cli.main import main


@pytest.fixture
def hyp(make_hypothesis):
    def make(dirichlet, coverage, flipped=False, p2p=None):
        return make_hypothesis(
            np.zeros(4, dtype=np.int64) if p2p is None else p2p, dirichlet, coverage, flipped
        )

    return make


S = ContestSettings()


@pytest.mark.parametrize(
    "d, c, gap, flipped, value, level",
    [
        (1.0, 0.0, None, False, 1.0, "high"),
        (1.1, 0.03, None, False, 0.5, "high"),  # halfway to the Dirichlet limit (1.2)
        (1.05, 0.225, None, False, 0.25, "medium"),  # a quarter of the coverage limit (0.3) left
        (1.0, 0.0, 0.03, False, 0.5, "high"),  # a rival 1.5 margins behind
        (1.0, 0.0, 0.015, False, 0.0, "low"),  # a rival within the margin (0.02)
        (1.3, 0.0, None, False, 0.0, "low"),  # torn
        (1.0, 0.0, None, True, 0.0, "low"),  # mirrored
    ],
)
def test_confidence_is_the_least_margin_to_a_doubt(hyp, d, c, gap, flipped, value, level):
    conf = Confidence.of(hyp(d, c, flipped), gap, S)
    assert conf.value == pytest.approx(value, abs=1e-3) and conf.level == level
    assert conf.report() == {
        "value": conf.value,
        "level": level,
        "dirichlet": round(d, 4),
        "coverage": round(c, 4),
        "gap": gap,
        "flipped": flipped,
    }


def test_a_doubted_map_has_no_confidence(hyp):
    assert Confidence.of(hyp(1.0, 0.0), None, S, doubted=True).level == "low"


def test_the_gap_counts_only_different_orientation_preserving_rivals(hyp):
    """Rivals that are the same map (apart nowhere) or flipped do not count."""

    class Spec:
        mass = np.full(4, 0.25)
        vertices = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])

    w = hyp(1.0, 0.05, p2p=np.array([0, 1, 2, 3]))
    same = hyp(1.01, 0.05, p2p=np.array([0, 1, 2, 3]))
    flipped = hyp(1.0, 0.05, flipped=True, p2p=np.array([3, 2, 1, 0]))
    other = hyp(1.04, 0.05, p2p=np.array([1, 0, 3, 2]))
    r = Ranking([w, same, flipped], Spec, Spec, S)
    assert r.winner is w and r.gap() is None
    r = Ranking([w, same, flipped, other], Spec, Spec, S)
    assert r.gap() == pytest.approx(0.04)


def test_confidence_in_the_result_the_json_and_the_summary(tmp_path, example_paths):
    a, b = example_paths
    res = sfop.match(a, b)
    c = res.confidence
    assert c.level == "high" and c.value > 0.5  # the example pair: a right map, no rival
    assert c.dirichlet == round(res.winner.quality.dirichlet, 4)
    r = CliRunner().invoke(main, ["match", a, b, "-o", str(tmp_path / "m.txt"), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["confidence"] == c.report()
    r = CliRunner().invoke(main, ["batch", "--template", b, a, "--out", str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 0, r.output
    with open(tmp_path / "out" / "summary.jsonl") as fh:
        (rec,) = [json.loads(ln) for ln in fh]
    assert rec["confidence"] == c.report()
