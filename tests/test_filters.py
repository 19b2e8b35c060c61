import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.special import roots_jacobi

import sfop
from sfop.errors import FilterBankError
from sfop.filters import jacobi_basis, meyer, parse_schedule, pcd_coefficients
from sfop_cli.main import main


def test_meyer_tight_frame():
    lam = np.linspace(0, 300.0, 2001)
    for n in (2, 4, 6, 9):
        G = (meyer(lam, n, 300.0) ** 2).sum(axis=0)
        np.testing.assert_allclose(G, 1.0, atol=1e-12)
    assert (meyer(np.array([450.0]), 6, 300.0) ** 2).sum() == pytest.approx(0.5)


@pytest.mark.parametrize("a,b", [(0, 0), (-0.5, -0.5), (1.0, 2.0)])
def test_jacobi_orthonormal(a, b):
    x, w = roots_jacobi(20, a, b)
    J = jacobi_basis(x, a, b, 8)
    np.testing.assert_allclose((J * w) @ J.T, np.eye(9), atol=1e-10)


def test_pcd_equals_multiplied_recurrence():
    rng = np.random.default_rng(1)
    alpha, gamma = rng.normal(size=(6, 9)), rng.normal(size=8)
    x = np.linspace(-1, 1, 50)
    w = pcd_coefficients(alpha, 0.9, gamma)
    via_recurrence = alpha @ jacobi_basis(x, 0.3, -0.2, 8, beta=0.9 * np.tanh(gamma))
    np.testing.assert_allclose(w @ jacobi_basis(x, 0.3, -0.2, 8), via_recurrence, atol=1e-12)


def test_presets_load_and_cover_families():
    names = sfop.preset_names()
    fams = {st.family for n in names for st in sfop.load_preset(n).stages}
    assert {"heat", "meyer", "zoomout", "jacobi"} <= fams
    assert "default" in names


def test_sizes_range_and_steps():
    s = parse_schedule(
        {
            "stages": [
                {"family": "zoomout", "sizes": {"start": 20, "stop": 32, "step": 5}},
                {"family": "meyer", "filters": 3, "k": 40, "iterations": 2},
            ]
        }
    )
    assert [size for _, size in s.steps()] == [20, 25, 30, 32, 40, 40]
    assert s.k_max == 40


def jac(extra):
    st = {"family": "jacobi", "order": 8, "filters": 6, "sizes": 50}
    st.update(extra)
    return {"stages": [{"family": "zoomout", "sizes": 30}, st]}


@pytest.mark.parametrize(
    "schedule,message",
    [
        (
            jac({"coefficients": [[0.0] * 9] * 5}),
            "stages[1].coefficients: expected 6 rows of 9 numbers, got 5 rows",
        ),
        (
            jac({"coefficients": [[0.0] * 9] * 5 + [[0.0] * 8]}),
            "stages[1].coefficients[5]: expected 9 numbers, got 8",
        ),
        (
            jac({"coefficients": [[0.0] * 9] * 5 + [[0.0] * 8 + ["x"]]}),
            "stages[1].coefficients[5][8]: expected a finite number",
        ),
        (
            jac({"pcd": {"alpha": [[1.0] * 9] * 6, "beta_prime": 1.0, "gamma": [0.1] * 7}}),
            "stages[1].pcd.gamma: expected 8 numbers, got 7",
        ),
        (jac({}), "stages[1]: give exactly one of 'coefficients' or 'pcd'"),
        ({"stages": [{"family": "wavelet", "sizes": 3}]}, "stages[0].family: unknown family"),
        ({"stages": [{"family": "heat", "sizes": 30}]}, "stages[0].times: missing"),
        (
            {"stages": [{"family": "heat", "times": [-1], "sizes": 30}]},
            "stages[0].times[0]: expected a non-negative number",
        ),
        ({"stages": [{"family": "meyer", "filters": 4}]}, "stages[0].sizes: missing"),
        (
            {"stages": [{"family": "meyer", "filters": 4, "sizes": 30, "iters": 2}]},
            "stages[0].iters: unknown key",
        ),
        ({"stages": []}, "stages: expected a non-empty list"),
        ({"stage": []}, "stages: missing"),
        (
            {"stages": [{"family": "zoomout", "sizes": {"start": 50, "stop": 20}}]},
            "stages[0].sizes: stop (20) is below start (50)",
        ),
        (
            {"stages": [{"family": "zoomout", "sizes": 30}], "init": {"directions": True}},
            "init.directions: expected one of auto, both, forward, got true",
        ),
        (
            {"stages": [{"family": "zoomout", "sizes": 30}], "init": {"refined": 0}},
            "init.refined: expected an integer >= 1, got 0",
        ),
        (
            {"stages": [{"family": "zoomout", "sizes": 30}], "init": {"scored": 1}},
            "init.scored: expected true or false, got 1",
        ),
    ],
)
def test_schedule_errors_name_json_path(schedule, message):
    with pytest.raises(FilterBankError) as exc:
        parse_schedule(schedule)
    assert str(exc.value).startswith(message)


def test_load_schedule_reports_file_and_line(tmp_path):
    p = tmp_path / "bank.json"
    p.write_text('{"stages": [\n {"family": "meyer",}\n]}')
    with pytest.raises(FilterBankError, match=r"bank.json, line 2: invalid JSON"):
        sfop.load_schedule(str(p))
    p.write_text(json.dumps(jac({"coefficients": [[0.0] * 9] * 5})))
    with pytest.raises(FilterBankError, match=r"bank.json: stages\[1\].coefficients: expected 6 rows"):
        sfop.load_schedule(str(p))


def test_unknown_preset():
    with pytest.raises(FilterBankError, match="unknown preset 'nope' \\(available: .*default"):
        sfop.load_preset("nope")


def test_init_directions_and_refined_are_kept():
    s = parse_schedule(
        {"stages": [{"family": "zoomout", "sizes": 30}], "init": {"directions": "both", "refined": 2}}
    )
    assert s.init == {"directions": "both", "refined": 2}


def test_default_preset_states_the_whole_default_init():
    from sfop.constants import DEFAULT_WEIGHTS
    from sfop.init import InitSettings

    stated = InitSettings.from_blocks(sfop.load_preset("default").init)
    builtin = InitSettings()
    assert stated.candidates == builtin.candidates and len(stated.candidates) == 8
    for name in ("k", "descriptor_step", "orientation", "directions", "refined", "scored", "turned"):
        assert getattr(stated, name) == getattr(builtin, name)
    assert sfop.load_preset("default").init["scored"] is True
    assert stated.weights == {k: v for k, v in DEFAULT_WEIGHTS.items() if k != "orientation"}
    r = CliRunner().invoke(main, ["filters", "show", "default"])
    assert r.exit_code == 0 and '"candidates": [{"k": 20, "orientation": 0.3}' in r.output


def test_every_family_validates_and_names_the_json_path():
    from sfop.filters import FAMILIES

    for name, family in FAMILIES.items():
        stage = {"family": name, "sizes": 20}
        for key in family.required:
            with pytest.raises(FilterBankError, match=rf"stages\[0\]\.{key}: missing"):
                parse_schedule({"stages": [stage]})
    with pytest.raises(FilterBankError, match=r"stages\[0\]\.sizes: expected an integer <= 10000"):
        parse_schedule({"stages": [{"family": "zoomout", "sizes": 10**12}]})
