"""The match options are declared once (sfop.options.MatchOptions) and reach every entry point."""

import dataclasses
import inspect

import click
import numpy as np
import pytest
from click.testing import CliRunner

import sfop
import sfop.batch
from sfop.options import Flag, MatchOptions
from sfop_cli.common import options_decorator
from sfop_cli.main import main


class _Stop(Exception):
    """Raised by a stand-in for sfop.match: the options got there."""


FLAGGED = [f for f in dataclasses.fields(MatchOptions) if f.init and f.metadata.get("flag") is not None]


def _cli_value(f):
    """(command-line words, the value MatchOptions should then hold) for one field."""
    flag = f.metadata["flag"]
    if flag.kind == "schedule":
        return ["--preset", "fast"], "fast"
    if flag.kind == "count":
        return [flag.flags[0], "7"], 7
    if flag.kind == "size":
        return [flag.flags[0], "64"], 64
    if flag.kind == "choice":
        choice = next(c for c in reversed(flag.choices) if c != f.default)
        return [flag.flags[0], choice], choice
    if flag.kind == "switch":
        on, off = flag.flags[0].split("/")
        return [off if f.default else on], not f.default
    raise AssertionError(f"a flag kind without a test value: {flag.kind}")


def _held(options, f):
    value = getattr(options, f.name)
    return value.name if f.metadata["flag"].kind == "schedule" else value


@pytest.mark.parametrize("f", FLAGGED, ids=[f.name for f in FLAGGED])
def test_every_option_reaches_match_batch_and_the_library(f, tmp_path, example_paths, monkeypatch):
    words, expected = _cli_value(f)
    seen = []

    def fake_match(*args, options=None, **kw):
        seen.append(options)
        raise _Stop

    monkeypatch.setattr(sfop, "match", fake_match)

    def fake_batch(pairs, out_dir, options=None, **kw):
        seen.append(options)
        return [], 0

    monkeypatch.setattr(sfop.batch, "run_batch", fake_batch)
    runner = CliRunner()
    r = runner.invoke(main, ["match", *example_paths, "-o", str(tmp_path / "m.txt"), *words])
    assert isinstance(r.exception, _Stop), r.output
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{example_paths[0]} {example_paths[1]}\n")
    r = runner.invoke(main, ["batch", str(pairs), "--out", str(tmp_path / "out"), *words])
    assert r.exit_code == 0, r.output
    assert len(seen) == 2 and all(isinstance(o, MatchOptions) for o in seen)
    assert [_held(o, f) for o in seen] == [expected, expected]
    # every other option keeps its default
    for g in FLAGGED:
        if g is not f and g.metadata["flag"].kind != "schedule":
            assert [getattr(o, g.name) for o in seen] == [g.default, g.default]
    # and the library takes it as a keyword of sfop.match, with the same default
    param = inspect.signature(sfop.pipeline.match).parameters[f.name]
    assert param.default == f.default
    assert f"{f.name} : " in sfop.pipeline.match.__doc__


def test_a_new_field_is_one_edit():
    # an options class with one more field: the command-line option comes with it
    @dataclasses.dataclass(frozen=True)
    class Extended(MatchOptions):
        extra: object = dataclasses.field(
            default="auto", metadata={"doc": "a new count", "flag": Flag(("--extra",), "count")}
        )

    got = []

    @click.command()
    @options_decorator(Extended)
    def cmd(options):
        got.append(options)

    r = CliRunner().invoke(cmd, ["--extra", "5", "-k", "40"])
    assert r.exit_code == 0, r.output
    assert isinstance(got[0], Extended) and got[0].extra == 5 and got[0].k == 40
    shown = CliRunner().invoke(cmd, ["--help"]).output
    assert "--extra N|auto" in shown and "A new count." in shown
    assert Extended(extra=3).kwargs()["extra"] == 3


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"k": 1}, "k must be an integer >= 2, got 1"),
        ({"samples": -1}, "samples must be 'auto' or a non-negative integer, got -1"),
        ({"contest_samples": "many"}, "contest_samples must be 'auto' or a non-negative integer, got 'many'"),
        ({"laplacian": "fem"}, "laplacian must be one of auto, cotan, robust, delaunay, got 'fem'"),
        ({"directions": "up"}, "directions must be one of auto, both, forward, got 'up'"),
        ({"nn_method": "brute"}, "nn_method must be one of auto, kdtree, blas, got 'brute'"),
        ({"unflip": "yes"}, "unflip must be True or False, got 'yes'"),
    ],
)
def test_bad_options_refused_before_reading_a_mesh(kwargs, message):
    with pytest.raises(sfop.InputError) as exc:
        sfop.match("no_such_a.off", "no_such_b.off", **kwargs)
    assert str(exc.value) == message
    with pytest.raises(TypeError, match="unexpected keyword argument 'sample'"):
        sfop.match("a.off", "b.off", sample=3)


def test_options_given_as_a_value_and_as_keywords(example_paths):
    opts = MatchOptions(filters="meyer", k=40, samples=0)
    A, B = sfop.prepare(example_paths[0], k=40), sfop.prepare(example_paths[1], k=40)
    one = sfop.match(A, B, options=opts)
    two = sfop.match(A, B, "meyer", k=40, samples=0)
    assert np.array_equal(one.p2p, two.p2p)
    assert opts.init_settings.directions == "auto"
    assert MatchOptions(directions="forward").init_settings.directions == "forward"
