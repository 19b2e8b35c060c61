"""sfop fit: schedules of the default's form, their search, and the command."""

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

import sfop
from sfop import design, fit
from sfop.batch import _pair
from sfop.filters import meyer, parse_schedule
from sfop.options import MatchOptions
from sfop_cli.main import main

# a bad base on purpose: ZoomOut to 24 only, on 60 eigenpairs
BAD = {
    "name": "bad",
    "init": {"candidates": [{"k": 20, "orientation": 1.0}], "turned": False, "recombine": False},
    "stages": [{"family": "zoomout", "sizes": {"start": 20, "stop": 24, "step": 2}}],
}


@pytest.fixture(scope="module")
def gt_dir(tmp_path_factory, example_gt):
    """The example pair's ground truth as .vts files (row k: the same point on a and b)."""
    d = tmp_path_factory.mktemp("gt")
    np.savetxt(d / "a.vts", np.arange(len(example_gt)) + 1, fmt="%d")
    np.savetxt(d / "b.vts", example_gt + 1, fmt="%d")
    return str(d)


@pytest.fixture(scope="module")
def example_fit(example_paths, gt_dir):
    """A fit of the bad base on the example pair, both ways."""
    a, b = example_paths
    data = fit.Data([_pair(a, b), _pair(b, a)], gt_dir=gt_dir)
    options = MatchOptions(filters=BAD, k=60)
    pairs = fit.prepare_pairs(data, options)
    return pairs, fit.fit(pairs, options.filters, rounds=3, max_cost=10)


def test_jacobi_fit_of_meyer_is_close_and_damping_smooths():
    x = np.linspace(-1, 1, 401)
    target = meyer((x + 1) / 2, 6, 1.0)
    stage = parse_schedule(
        {"stages": [design.Design(20, 20, 1, "jacobi", 6, 1.0, 100, 0, 10, 1)._bank() | {"sizes": 100}]}
    )
    h = stage.stages[0].bank((x + 1) / 2, 1.0)
    assert np.sqrt(np.mean((h - target) ** 2)) < 0.03
    w1, w5 = design.jacobi_meyer(6, 1.0), design.jacobi_meyer(6, 0.5)
    np.testing.assert_allclose(w5, w1 * 0.5 ** np.arange(w1.shape[1]))


@pytest.mark.parametrize("name", ["default", "fast", "nonisometric", "zoomout"])
def test_design_of_a_preset_gives_back_its_steps(name):
    s = sfop.load_preset(name)
    d = design.design_of(s)
    again = parse_schedule(design.schedule_json(d, s, "x", "y"))
    assert [(st.family, st.params, size) for st, size in again.steps()] == [
        (st.family, st.params, size) for st, size in s.steps()
    ]
    assert again.init == s.init


def test_a_schedule_of_another_form_is_refused_in_one_line(example_fit):
    pairs, _ = example_fit
    heat = sfop.load_preset("heat")
    assert design.design_of(heat) is None
    with pytest.raises(sfop.InputError, match="heat: sfop fit starts from a schedule of the default's form"):
        fit.fit(pairs, heat)


def test_neighbours_are_valid_distinct_and_within_k():
    d = design.design_of(sfop.load_preset("default"))
    for k in (200, 120):
        near = d.neighbours(k)
        assert len(set(near)) == len(near) and d not in near
        assert all(n.valid(k) and n.size <= k and n.warm_stop <= k for n in near)
        # every neighbour is one schedule the parser accepts
        for n in near:
            parse_schedule({"stages": n.stages()})
    assert {n.bank for n in d.neighbours(200)} == {"none", "meyer", "jacobi"}


def test_fit_improves_on_a_bad_base(example_fit, example_error, example_paths):
    pairs, res = example_fit
    assert res.base == design.design_of(parse_schedule(BAD))
    assert res.fitted and res.best != res.base
    assert res.final.error < res.base_final.error
    # the fit's own measure agrees with an independent one at every ground-truth point
    fitted = parse_schedule(design.schedule_json(res.best, parse_schedule(BAD), "fitted", ""))
    a, b = example_paths
    full = [
        example_error(
            sfop.match(
                a,
                b,
                fitted,
                k=60,
                p2p_init=pairs[0].shape_a.repair.pull_map(pairs[0].start, pairs[0].shape_b.repair),
            ).p2p
        ),
        example_error(
            sfop.match(
                a,
                b,
                parse_schedule(BAD),
                k=60,
                p2p_init=pairs[0].shape_a.repair.pull_map(pairs[0].start, pairs[0].shape_b.repair),
            ).p2p
        ),
    ]
    assert full[0] < full[1]
    assert abs(100 * full[1] - res.base_final.errors[0]) < 0.1 * 100 * full[1]
    assert all(t.round <= 3 for t in res.trials)


def test_the_cli_writes_a_schedule_that_reads_back(tmp_path, example_paths, gt_dir):
    a, b = example_paths
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{a} {b}\n")
    test = tmp_path / "test.txt"
    test.write_text(f"{b} {a}\n")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(BAD))
    out = tmp_path / "fitted.json"
    args = [
        "fit",
        str(pairs),
        "--gt-dir",
        gt_dir,
        "-o",
        str(out),
        "--filters",
        str(bad),
        "-k",
        "60",
        "--rounds",
        "1",
        "--max-cost",
        "10",
        "--test",
        str(test),
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[-1] == f"wrote {out}"
    s = sfop.load_schedule(str(out))
    rec = json.loads(out.read_text())["fit"]
    assert rec["base"] == "bad" and rec["objective"] == "truth" and rec["train"]["pairs"] == ["a__b"]
    assert rec["fitted"] and rec["train"]["error"] < rec["train"]["base_error"]
    assert s.name == "fitted" and [st.family for st in s.stages][0] == "zoomout"
    t = rec["test"]
    assert t["pairs"] == ["b__a"] and t["sharing_a_shape_with_training"] == ["b__a"]
    assert t["measured_by"] == "truth"
    line = (
        f"test geodesic error {t['error']:.3f} (base {t['base_error']:.3f}) over 1 pairs, "
        "1 sharing a shape with training"
    )
    assert line in r.output.splitlines()
    # a second run refuses to overwrite it
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 1 and "output exists" in r.output


def test_bad_fit_inputs_get_one_line(tmp_path, example_paths, gt_dir):
    a, b = example_paths
    empty = tmp_path / "empty.txt"
    empty.write_text("# nothing\n")
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{a} {b}\n")
    out = str(tmp_path / "o.json")
    cases = [
        (["fit", str(empty), "--gt-dir", gt_dir, "-o", out], f"{empty}: no pairs"),
        (
            ["fit", str(pairs), "--gt-dir", str(tmp_path), "-o", out],
            f"{tmp_path / 'a.vts'}: no ground truth for a",
        ),
        (["fit", str(pairs), "-o", out], "a fit without ground truth needs landmarks (--landmarks-dir)"),
        (
            ["fit", str(pairs), "--landmarks-dir", str(tmp_path), "-o", out],
            f"{tmp_path / 'a.txt'}: no landmarks for a",
        ),
    ]
    for args, line in cases:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 1, r.output
        assert r.output == f"sfop: error: {line}\n"
        assert not os.path.exists(out)


def test_a_fit_record_must_be_an_object(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"stages": [{"family": "zoomout", "sizes": 20}], "fit": [1]}))
    with pytest.raises(sfop.FilterBankError, match=r"s.json: fit: expected an object"):
        sfop.load_schedule(str(p))


def test_a_design_that_covers_worse_on_most_pairs_is_refused():
    base = fit.Score(1.0, [1.0] * 10, [0.3] * 10)
    worse = fit.Score(0.5, [0.5] * 10, [0.31] * 10)
    assert (
        worse.covers_worse(base) == "its maps cover the target less evenly than the base's on 10 of 10 pairs"
    )
    # 6 of 10 is what a fair coin gives: no evidence
    mixed = fit.Score(0.5, [0.5] * 10, [0.31] * 6 + [0.29] * 4)
    assert mixed.covers_worse(base) == ""
