"""The attenuate command end to end: results, curves, and one-line errors with exit status 2."""

import contextlib
import json

import numpy as np
import pytest
from blendatten_app.cli import main
from cli_runner import run
from reference import dense_manipulation, dense_solve, drag_prior_costs, random_model

from blendatten_core import AttenuationSolver, Selection
from blendatten_core.io import read_npz, write_npz
from blendatten_core.units import format_mm


@pytest.fixture
def files(tmp_path, rng):
    model = random_model(rng, n=30, m=5, names=["jawOpen", "jawLeft", "browUp", "blink", "smile"])
    write_npz(tmp_path / "rig.npz", model)
    selection = Selection.from_vertices([1, 2, 3]).add([7], "y", weight=0.5)
    (tmp_path / "sel.json").write_text(json.dumps(selection.to_json()))
    (tmp_path / "w.json").write_text(json.dumps({"weights": {"jawOpen": 0.8, "browUp": 0.4}}))
    (tmp_path / "ref.json").write_text(json.dumps({"weights": {"blink": 0.6}}))
    return tmp_path, model, selection


def test_attenuate_json_end_to_end(files):
    tmp, model, selection = files
    out = tmp / "out.json"
    result = run(
        "attenuate", tmp / "rig.npz", "--select", tmp / "sel.json", "--weights", tmp / "w.json",
        "--ref", tmp / "ref.json", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "removed" in result.stdout and str(out) in result.stdout
    written = json.loads(out.read_text())
    assert set(written["weights"]) == set(model.names)
    w_slider = model.weight_vector({"jawOpen": 0.8, "browUp": 0.4})  # missing names are 0
    w_ref = model.weight_vector({"blink": 0.6})
    # Within the slider ranges by default.
    expected = dense_solve(model, selection, written["alpha"], w_slider, w_ref, bounds=True)
    assert np.allclose(model.weight_vector(written["weights"]), expected, atol=1e-9)
    assert written["bounded"] is True
    solver = AttenuationSolver(model, selection)
    assert written["alpha"] == pytest.approx(solver.default_alpha)
    metrics = written["metrics"]
    assert set(metrics) == {
        "selected_motion_before_mm",
        "selected_motion_after_mm",
        "selected_motion_removed",
        "selected_rss_before_mm",
        "selected_rss_after_mm",
        "weighted_selected_rss_before_mm",
        "weighted_selected_rss_after_mm",
        "unselected_deviation",
        "sliders_changed",
    }
    # The selected motion is the furthest held vertex's, as the printed line gives it; the
    # root sums of squares (plain, and weighted as the solve weighs the soft vertex 7) beside.
    applied = model.weight_vector(written["weights"])
    mm = 1000.0  # the NPZ is in metres

    def furthest(weights):
        moved = (model.blend(weights) - model.blend(w_ref))[selection.vertices]
        held = selection.axis_mask(model.n_vertices)[selection.vertices]
        return mm * np.linalg.norm(np.where(held, moved, 0.0), axis=1).max()

    assert metrics["selected_motion_before_mm"] == pytest.approx(furthest(w_slider))
    assert metrics["selected_motion_after_mm"] == pytest.approx(furthest(applied))
    assert metrics["selected_motion_removed"] == pytest.approx(
        1 - metrics["selected_motion_after_mm"] / metrics["selected_motion_before_mm"]
    )
    assert (
        f"selected motion {format_mm(metrics['selected_motion_before_mm'], 'mm')}" in result.stdout
    )
    rows = model.deltas.toarray()[selection.coordinates]
    assert metrics["selected_rss_before_mm"] == pytest.approx(
        mm * np.linalg.norm(rows @ (w_slider - w_ref))
    )
    assert metrics["weighted_selected_rss_before_mm"] < metrics["selected_rss_before_mm"]
    assert metrics["selected_motion_after_mm"] < metrics["selected_motion_before_mm"]
    # The model is in metres (as the NPZ says): the lengths are a thousand times the solver's.
    solver = AttenuationSolver(model, selection, bounds=True)
    metrics_before = solver.solve(w_slider, w_ref).metrics
    assert metrics["selected_motion_before_mm"] == pytest.approx(
        1000 * metrics_before.selected_motion_before
    )
    # --unbounded: the paper's formula as written.
    result = run(
        "attenuate", tmp / "rig.npz", "--select", tmp / "sel.json", "--weights", tmp / "w.json",
        "--ref", tmp / "ref.json", "--out", out, "--unbounded",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    written = json.loads(out.read_text())
    expected = dense_solve(model, selection, written["alpha"], w_slider, w_ref)
    assert np.allclose(model.weight_vector(written["weights"]), expected, atol=1e-9)
    assert written["bounded"] is False


def test_attenuate_options(files):
    tmp = files[0]
    out = tmp / "out.json"
    args = ["attenuate", str(tmp / "rig.npz"), "--select", str(tmp / "sel.json")]
    args += ["--weights", str(tmp / "w.json"), "--out", str(out)]
    assert main([*args, "--alpha", "25", "--free", "jawOpen,smile"]) == 0
    written = json.loads(out.read_text())
    assert written["alpha"] == 25.0
    w = written["weights"]
    assert w["browUp"] == 0.4 and w["jawLeft"] == 0.0 and w["blink"] == 0.0  # locked
    assert all(0.0 <= value <= 1.0 for value in w.values())
    # Prefer few sliders: an L1 term on the correction, within the ranges.
    assert main([*args, "--few-sliders"]) == 0
    few = json.loads(out.read_text())
    assert few["few_sliders"] == pytest.approx(0.05) and few["bounded"]
    assert main(args) == 0
    plain = json.loads(out.read_text())
    assert few["metrics"]["sliders_changed"] <= plain["metrics"]["sliders_changed"]
    with pytest.raises(SystemExit) as refused:  # a strength is between 0 and 1
        main([*args, "--few-sliders", "2"])
    assert refused.value.code == 2
    assert main([*args, "--free", "used", "--alpha", "inf", "--unbounded"]) == 0
    written = json.loads(out.read_text())
    assert written["alpha"] == "inf"
    assert written["weights"]["jawLeft"] == 0.0 and written["weights"]["blink"] == 0.0


def test_attenuate_curve(files):
    tmp, model, selection = files
    frames = 400
    t = np.linspace(0, 1, frames)
    lines = ["frame,jawOpen,browUp"] + [
        f"{i},{float(a)!r},{float(b)!r}" for i, a, b in zip(range(frames), t, t[::-1], strict=True)
    ]
    (tmp / "curve.csv").write_text("\n".join(lines) + "\n")
    out = tmp / "out.csv"
    args = ["attenuate", tmp / "rig.npz", "--select", tmp / "sel.json"]
    result = run(*args, "--weights", tmp / "curve.csv", "--ref", tmp / "ref.json", "--out", out)
    assert result.returncode == 0, result.stderr
    rows = [line.split(",") for line in out.read_text().splitlines()]
    header = rows[0]
    assert header[:3] == ["frame", "jawOpen", "browUp"]
    assert set(header[3:]) <= set(model.names) - {"jawOpen", "browUp"}
    solver = AttenuationSolver(model, selection, bounds=True)
    w_ref = model.weight_vector({"blink": 0.6})
    for row in (rows[1], rows[200], rows[-1]):
        frame = int(row[0])
        applied = solver.solve(
            model.weight_vector({"jawOpen": t[frame], "browUp": t[::-1][frame]}),
            w_ref,
        ).weights
        got = dict(zip(header[1:], map(float, row[1:]), strict=True))
        for name, value in got.items():
            assert value == pytest.approx(applied[model.target_index(name)], abs=1e-12)
        missing = set(model.names) - set(got)
        assert all(applied[model.target_index(name)] == 0.0 for name in missing)


def bad(tmp, model_path=None, select=None, weights=None, out=None, extra=()):
    args = [
        "attenuate",
        str(model_path or tmp / "rig.npz"),
        "--select",
        str(select or tmp / "sel.json"),
    ]
    args += [
        "--weights",
        str(weights or tmp / "w.json"),
        "--out",
        str(out or tmp / "out.json"),
        *extra,
    ]
    return run(*args)


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda t: dict(model_path=t / "missing.npz"), "missing.npz: no such file"),
        (lambda t: dict(model_path=t / "rig.fbx"), "unknown model format '.fbx'"),
        (
            lambda t: dict(model_path=(t / "junk.npz", (t / "junk.npz").write_text("junk"))[0]),
            "junk.npz: not a readable NPZ",
        ),
        (
            lambda t: dict(select=(t / "s.json", (t / "s.json").write_text("{oops"))[0]),
            "s.json: malformed JSON",
        ),
        (
            lambda t: dict(
                select=(t / "s.json", (t / "s.json").write_text('{"selection": [{"vertex": 30}]}'))[
                    0
                ]
            ),
            "s.json: selection entry 0: vertex 30 is out of range",
        ),
        (
            lambda t: dict(
                weights=(t / "x.json", (t / "x.json").write_text('{"weights": {"jawOpn": 1}}'))[0]
            ),
            "x.json: unknown target name 'jawOpn'; did you mean jawOpen",
        ),
        (
            lambda t: dict(
                weights=(t / "x.json", (t / "x.json").write_text('{"weights": [1, 2]}'))[0]
            ),
            "x.json: expected an object",
        ),
        (
            lambda t: dict(
                weights=(t / "c.csv", (t / "c.csv").write_text("frame,jawOpen\n0,abc\n"))[0],
                out=t / "o.csv",
            ),
            "c.csv: line 2, column 'jawOpen': weight 'abc' is not a number",
        ),
        (
            lambda t: dict(
                weights=(t / "c.csv", (t / "c.csv").write_text("frame,jaw\n0,1\n"))[0],
                out=t / "o.csv",
            ),
            "c.csv: unknown target name 'jaw'",
        ),
        (lambda t: dict(out=t / "nowhere" / "o.json"), "the output folder does not exist"),
        (lambda t: dict(out=t / "o.csv"), "the output must be a .json file"),
        (lambda t: dict(extra=("--free", "jawOpen,nose")), "unknown target name 'nose'"),
        (lambda t: dict(extra=("--alpha", "inf")), "--alpha inf holds the selection exactly"),
        (
            lambda t: dict(
                weights=(
                    t / "x.json",
                    (t / "x.json").write_text('{"weights": {"jawOpen": 1e308}}'),
                )[0]
            ),
            "must lie within",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(files, setup, message):
    tmp, *_ = files
    before = set(tmp.iterdir())
    kwargs = setup(tmp)
    created = set(tmp.iterdir()) - before  # the bad input files themselves
    result = bad(tmp, **kwargs)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert set(tmp.iterdir()) == before | created  # nothing written, no temporary left


def test_bad_npz_contents(tmp_path):
    np.savez(tmp_path / "a.npz", neutral=np.zeros((3, 3)), names=np.array(["a"]))
    np.savez(
        tmp_path / "b.npz",
        neutral=np.zeros((3, 3)),
        names=np.array(["a"]),
        deltas=np.zeros((1, 4, 3)),
    )
    np.savez(
        tmp_path / "c.npz",
        neutral=np.zeros((3, 3)),
        names=np.array([], dtype=str),
        deltas=np.zeros((0, 3, 3)),
    )
    np.savez(
        tmp_path / "d.npz",
        neutral=np.full((3, 3), np.nan),
        names=np.array(["a"]),
        deltas=np.zeros((1, 3, 3)),
    )
    from blendatten_core import InputError

    for name, message in [
        ("a", "missing array 'deltas'"),
        ("b", "deltas must have shape"),
        ("c", "zero targets"),
        ("d", "NaN"),
    ]:
        with pytest.raises(InputError, match=message) as error:
            read_npz(tmp_path / f"{name}.npz")
        assert str(error.value).startswith(str(tmp_path / f"{name}.npz"))


def test_npz_round_trip(tmp_path, rng):
    model = random_model(rng, sparsity=0.7, faces=True)
    write_npz(tmp_path / "m.npz", model)
    back = read_npz(tmp_path / "m.npz")
    assert back.names == model.names
    assert np.array_equal(back.neutral, model.neutral)
    assert np.array_equal(back.faces, model.faces)
    assert (back.deltas != model.deltas).nnz == 0


def test_dense_npz_form_from_the_issue(tmp_path, rng):
    deltas = rng.normal(size=(2, 4, 3))
    np.savez(
        tmp_path / "m.npz",
        neutral=np.zeros((4, 3)),
        deltas=deltas,
        names=np.array(["a", "b"]),
        faces=np.array([[0, 1, 2]]),
    )
    model = read_npz(tmp_path / "m.npz")
    assert np.array_equal(model.dense_deltas(), deltas) and model.faces.tolist() == [[0, 1, 2]]


def test_example_then_attenuate_its_files(tmp_path):
    result = run("example", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()

    def held_mm(start: str) -> float:
        line = next(line for line in lines if line.startswith(start))
        return float(line[len(start) :].split()[0])

    without = held_mm("without attenuation")
    assert held_mm("within slider ranges (default)") < 0.5 * without  # mm of the held points
    assert held_mm("paper's formula, all sliders") < 0.5 * without
    out = tmp_path / "out.json"
    result = run(
        "attenuate", "--select", tmp_path / "sel.json", "--weights", tmp_path / "w.json",
        "--ref", tmp_path / "ref.json", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    removed = json.loads(out.read_text())["metrics"]
    assert removed["selected_motion_after_mm"] < 0.5 * removed["selected_motion_before_mm"]


def test_example_suggests_commands_that_name_the_model(tmp_path):
    """Run as printed, the suggested attenuate command uses the same rig (not the embedded face)."""
    import shlex

    import rigs

    neutral = rigs.write_obj_rig(tmp_path / "rig")
    result = run("example", neutral, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    suggested = shlex.split(result.stdout.strip().splitlines()[-1])
    assert suggested[:3] == ["blendatten", "attenuate", str(neutral)]
    again = run(*suggested[1:])
    assert again.returncode == 0, again.stderr
    assert "weights unchanged" not in again.stdout + again.stderr
    assert json.loads((tmp_path / "out.json").read_text())["metrics"]["sliders_changed"] > 0


def test_example_picks_its_case_from_the_data_when_names_are_not_arkit(files):
    tmp, *_ = files
    result = run("example", tmp / "rig.npz")
    assert result.returncode == 0, result.stderr
    assert "the target names are not ARKit's: case chosen from the data" in result.stdout


def test_manipulate_end_to_end(files):
    """A drag from a pose with a pin and a held selection: the weights are the dense
    reference's, the metrics say how near the vertex came and what the hold kept."""
    tmp, model, selection = files
    out = tmp / "drag.json"
    result = run(
        "manipulate", tmp / "rig.npz", "--weights", tmp / "w.json", "--drag", "5:0.2,-0.1,0.3",
        "--drag", "9:0,0.1,0", "--pin", "12", "20", "--select", tmp / "sel.json", "--alpha", "3",
        "--unbounded", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "reached within" in result.stdout and "held motion" in result.stdout
    written = json.loads(out.read_text())
    from blendatten_core.manipulation import DragTarget

    drags = [DragTarget.along(5, (0.2, -0.1, 0.3)), DragTarget.along(9, (0.0, 0.1, 0.0))]
    w_start = model.weight_vector({"jawOpen": 0.8, "browUp": 0.4})
    costs = drag_prior_costs(model, drags, w_start)  # the default prior's
    change = dense_manipulation(model, w_start, drags, pins=(12, 20), held=selection, alpha=3.0,
                                costs=costs)  # fmt: skip
    assert np.allclose(model.weight_vector(written["weights"]), w_start + change, atol=1e-9)
    assert written["pins"] == [12, 20] and written["alpha"] == 3.0 and not written["bounded"]
    metrics = written["metrics"]
    moved = model.selected_rows(3 * 5 + np.arange(3)) @ change
    gap = np.linalg.norm(moved - [0.2, -0.1, 0.3])
    assert metrics["reach_errors_mm"][0] == pytest.approx(model.to_mm(gap), rel=1e-6)
    assert metrics["held_motion_mm"] < metrics["held_motion_unheld_mm"]
    pins = [np.linalg.norm(model.selected_rows(3 * v + np.arange(3)) @ change) for v in (12, 20)]
    assert metrics["pin_motion_mm"] == pytest.approx(model.to_mm(max(pins)), rel=1e-6)
    assert metrics["sliders_changed"] == int((np.abs(change) > 0.01).sum())


def test_manipulate_stays_in_the_slider_ranges_by_default(files):
    tmp = files[0]
    out = tmp / "drag.json"
    assert (
        main(["manipulate", str(tmp / "rig.npz"), "--drag", "3:50,50,50", "--out", str(out)]) == 0
    )
    written = json.loads(out.read_text())
    assert written["bounded"] and written["alpha"] is None
    assert all(0.0 <= value <= 1.0 for value in written["weights"].values())
    assert written["metrics"]["held_motion_unheld_mm"] is None


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--drag", "30:0,0,0"), "rig.npz: vertex 30 is out of range (0..29)"),
        (("--drag", "1:0,0,0", "--pin", "31"), "rig.npz: vertex 31 is out of range"),
        (("--drag", "1:0,0,0", "--pin", "1"), "vertex 1 is both dragged and pinned"),
        (("--drag", "1:0,0,0", "--pin", "4", "4"), "vertex 4 is pinned twice"),
        (("--drag", "1:0,0,0", "--drag", "1:0,1,0"), "vertex 1 is dragged twice"),
        (("--drag", "1:1e160,0,0"), "over 10 times the face ("),
        (("--drag", "-1:0,1,0"), "rig.npz: vertex -1 is out of range (0..29)"),
        (("--drag", "1:0,0,0", "--pin", "-2"), "rig.npz: vertex -2 is out of range (0..29)"),
        (("--drag", "1:0,0"), "expected VERTEX:dx,dy,dz"),
        (("--drag", "x:0,0,0"), "expected VERTEX:dx,dy,dz"),
        (("--drag", "1:0,inf,0"), "expected VERTEX:dx,dy,dz"),
        (("--drag", "1:0,0,0", "--pin", "x"), "expected a vertex index"),
        (("--drag", "1:0,0,0", "--alpha", "-5"), "must be >= 0"),
        (("--drag", "1:0,0,0", "--alpha", "5"), "--alpha is the weight of the --select"),
        (("--drag", "1:0,0,0", "--weights", "MISSING"), "missing.json: no such file"),
        (("--drag", "1:0,0,0", "--select", "BADSEL"), "s.json: malformed JSON"),
        (("--drag", "1:0,0,0", "--out", "OUT.csv"), "the output must be a .json file"),
        (("--drag", "1:0,0,0", "--out", "nowhere/o.json"), "the output folder does not exist"),
    ],
)
def test_manipulate_bad_input_is_one_line_and_exit_2(files, extra, message):
    tmp, *_ = files
    (tmp / "s.json").write_text("{oops")
    replace = {"MISSING": str(tmp / "missing.json"), "BADSEL": str(tmp / "s.json")}
    replace |= {"OUT.csv": str(tmp / "o.csv"), "nowhere/o.json": str(tmp / "nowhere" / "o.json")}
    extra = [replace.get(word, word) for word in extra]
    if "--out" not in extra:
        extra += ["--out", str(tmp / "drag.json")]
    before = set(tmp.iterdir())
    result = run("manipulate", tmp / "rig.npz", *extra)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert message in lines[-1], result.stderr
    if not lines[-1].startswith("blendatten manipulate: error: argument"):  # argparse's usage
        assert len(lines) == 1, result.stderr
    assert set(tmp.iterdir()) == before  # nothing written


def test_manipulate_with_an_infinite_or_huge_a_holds_firmly(files):
    tmp = files[0]
    args = ["manipulate", str(tmp / "rig.npz"), "--drag", "5:0.2,-0.1,0.3"]
    args += ["--select", str(tmp / "sel.json"), "--unbounded"]
    results = {}
    for alpha in ("inf", "1e200", "1e8"):
        out = tmp / f"drag-{alpha}.json"
        assert main([*args, "--alpha", alpha, "--out", str(out)]) == 0
        results[alpha] = json.loads(out.read_text())
    assert results["inf"]["alpha"] == "inf"
    for alpha in ("inf", "1e200"):
        assert results[alpha]["weights"] == pytest.approx(results["1e8"]["weights"], abs=1e-9)
    metrics = results["inf"]["metrics"]
    assert metrics["held_motion_mm"] < 1e-3 * metrics["held_motion_unheld_mm"]


def test_manipulate_prefers_few_sliders_on_request(tmp_path):
    """``--few-sliders [S]`` applies to drags as to attenuation (it was refused before)."""
    from blendatten_core.examples import most_moved_vertices
    from blendatten_core.resources import default_model

    corner = int(most_moved_vertices(default_model(), "mouthSmileLeft", 1)[0])
    records = {}
    for name, extra in (
        ("plain", []),
        ("few", ["--few-sliders"]),
        ("strong", ["--few-sliders", "0.1"]),
    ):
        out = tmp_path / f"{name}.json"
        assert main(["manipulate", "--drag", f"{corner}:0,0.01,0", *extra, "--out", str(out)]) == 0
        records[name] = json.loads(out.read_text())
    assert records["plain"]["few_sliders"] == 0.0
    assert records["few"]["few_sliders"] == pytest.approx(0.05)
    assert records["strong"]["few_sliders"] == pytest.approx(0.1)
    changed = {name: record["metrics"]["sliders_changed"] for name, record in records.items()}
    assert changed["few"] < changed["plain"] and changed["strong"] < changed["plain"]


@pytest.mark.parametrize("bounded", [True, False])
def test_alpha_hold_finds_the_a_that_removes_that_share(tmp_path, bounded):
    """``--alpha hold=0.9``: the a that removes 90% of this move's selected motion."""
    from blendatten_core import Selection
    from blendatten_core.resources import default_model
    from blendatten_core.solver import AttenuationSolver

    (tmp_path / "sel.json").write_text(json.dumps({"selection": [
        {"vertex": 100, "axes": "xyz"}, {"vertex": 101, "axes": "xyz"}]}))  # fmt: skip
    weights = {"jawOpen": 0.6, "mouthSmileLeft": 0.5, "browInnerUp": 0.5}
    (tmp_path / "w.json").write_text(json.dumps({"weights": weights}))
    extra = [] if bounded else ["--unbounded"]
    out = tmp_path / "out.json"
    assert main(["attenuate", "--select", str(tmp_path / "sel.json"), "--weights",
                 str(tmp_path / "w.json"), "--alpha", "hold=0.9", *extra, "--out", str(out)]) == 0  # fmt: skip
    alpha = json.loads(out.read_text())["alpha"]
    model = default_model()
    solver = AttenuationSolver(model, Selection.from_vertices([100, 101]), bounds=bounded)
    w = np.array([weights.get(name, 0.0) for name in model.names])

    def removed(a):
        solver.configure(alpha=a)
        return solver.solve(w, np.zeros(model.n_targets)).metrics.selected_motion_removed

    assert alpha > solver.default_alpha  # the default removes less
    assert removed(alpha) == pytest.approx(0.9, abs=1e-6)
    assert removed(alpha * 0.99) < 0.9


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (["attenuate", "--weights", "W", "--alpha", "hold=1"], "0 < F < 1"),
        (
            ["attenuate", "--weights", "CLIP", "--rate", "30", "--alpha", "hold=0.9"],
            "finds the a of one pose's move",
        ),
    ],
)
def test_alpha_hold_is_refused_where_it_has_no_meaning(tmp_path, capsys, command, message):
    (tmp_path / "sel.json").write_text(json.dumps({"selection": [{"vertex": 1, "axes": "y"}]}))
    (tmp_path / "w.json").write_text(json.dumps({"weights": {"jawOpen": 0.5}}))
    (tmp_path / "clip.csv").write_text("frame,jawOpen\n0,0.1\n1,0.2\n")
    paths = {"W": str(tmp_path / "w.json"), "CLIP": str(tmp_path / "clip.csv")}
    command = [paths.get(word, word) for word in command]
    with contextlib.suppress(SystemExit):
        code = main([*command, "--select", str(tmp_path / "sel.json"),
                     "--out", str(tmp_path / ("o.csv" if "CLIP" in str(command) or
                                              "clip.csv" in " ".join(command) else "o.json"))])  # fmt: skip
        assert code == 2
    assert message in capsys.readouterr().err
