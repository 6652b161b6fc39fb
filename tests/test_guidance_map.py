"""The guidance map (``hamcheck bench guidance-map``): its grid, the verdict of a point and the
rule read off the points (hand-made ratios), the candidates' ranking (samples whose error is
known by construction), and a tiny map end to end on checkpoints trained here, whose ratios
equal the ones computed directly from its runs' metrics.csv."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import run_main
from hamcheck.errors import InputError
from hamcheck.study.guidance_map import rule as R
from hamcheck.study.guidance_map.grid import Energy, Model, cells

MODELS = [Model("a", "dpf", Path("a.pt"), 10), Model("b", "dpf", Path("b.pt"))]
ENERGIES = [Energy("exact", "pinocchio"), Energy("hnn", "hnn.pt"), Energy("weak", "weak.pt")]


def test_the_grid_skips_what_cannot_run():
    """Gradient guidance needs a differentiable energy; the paper's SNIS setting runs only
    with the energies named."""
    made = cells(MODELS, ENERGIES, paper_energies=["hnn"])
    names = [c.name for c in made]
    assert "a--exact--gradient" not in names and "a--hnn--gradient" in names
    assert [n for n in names if n.endswith("snis-paper")] == [
        "a--hnn--snis-paper",
        "b--hnn--snis-paper",
    ]
    assert len(names) == 2 * (3 + 1 + 2) and names[0].startswith("a--")
    assert len(cells(MODELS, ENERGIES)) == 2 * (3 + 3 + 2)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"settings": ("snis", "annealed")}, "unknown setting annealed"),
        ({"paper_energies": ["nope"]}, "are not energies"),
    ],
)
def test_the_grid_refuses(kw, message):
    with pytest.raises(InputError, match=message):
        cells(MODELS, ENERGIES, **kw)


def test_labels_must_be_unique():
    with pytest.raises(InputError, match="unique"):
        cells([MODELS[0], MODELS[0]], ENERGIES)
    with pytest.raises(InputError, match="unique"):
        cells([Model("a--b", "dpf", Path("x.pt"))], ENERGIES)


def _r(ratio, low, high):
    return {"ratio": ratio, "ci_low": low, "ci_high": high}


@pytest.mark.parametrize(
    ("r", "word"),
    [
        (_r(0.7, 0.6, 0.8), R.GAINS_20),
        (_r(0.9, 0.85, 0.95), R.GAINS),
        (_r(1.3, 1.1, 1.5), R.HURTS),
        (_r(1.0, 0.9, 1.1), R.NO_GAIN),  # MDR 1 / 1.1 = 0.91: a 20 % effect resolvable
        (_r(1.0, 0.5, 2.0), R.CANNOT_TELL),  # MDR 0.5
        (None, R.CANNOT_TELL),
        (_r(None, None, None), R.CANNOT_TELL),
    ],
)
def test_the_verdict_of_a_point(r, word):
    assert R.verdict(r) == word


def _p(x, r, energy="hnn", spread=0.1):
    return {"energy": energy, "unguided_nmse_q": x, "rmse_q": r, "setting": "snis", "m": 4,
            "ranking": {"spread": spread, "within": 0.5}}  # fmt: skip


def test_the_rule_read_off_hand_made_points():
    """Two points gain ≥ 20 % (at 1e-2 and 1e-1, every point from 1e-2 up), one at 1e-3
    cannot tell, two below gain nothing or lose."""
    pts = [
        _p(1e-5, _r(1.0, 0.95, 1.05), spread=0.5), _p(1e-4, _r(1.2, 1.1, 1.3)),
        _p(1e-3, _r(0.8, 0.4, 1.6)), _p(1e-2, _r(0.7, 0.6, 0.8), spread=0.3),
        _p(1e-1, _r(0.5, 0.4, 0.6), spread=0.4), _p(1e-1, _r(0.5, 0.4, 0.6), "other"),
    ]  # fmt: skip
    rule = R.energy_rule(pts, "hnn")
    assert rule["points"] == 5 and rule["gain_x"] == [1e-2, 1e-1] and rule["gain_above"] == 1e-2
    assert rule["flat"] == 2 and rule["flat_span"] == [1e-5, 1e-4]
    assert rule["verdicts"] == {R.NO_GAIN: 1, R.HURTS: 1, R.CANNOT_TELL: 1, R.GAINS_20: 2}
    # Gains at spreads 0.3 and 0.4; of the three points with a spread >= 0.3, two gain.
    assert rule["gain_spread"] == 0.3 and (rule["gains_wide"], rule["points_wide"]) == (2, 3)
    assert rule["median_spread"] == 0.3 and rule["median_within"] == 0.5
    text = R.rule_sentence(rule, {"dH_dq": 0.01, "dH_dp": 0.02})
    assert (
        "at 2 of 5 points (unguided NMSE_q 0.01, 0.1), at every point from unguided NMSE_q 0.01 up"
        in text
    )
    assert "no gain or a loss at 2 (unguided NMSE_q 1e-05–0.0001)" in text
    assert "cannot tell at this n at 1" in text and "∂H/∂p 2.0%" in text
    # A gain below a point that does not gain: no 'every point from' clause.
    mixed = R.energy_rule(
        [*pts[:3], _p(1e-3, _r(0.5, 0.4, 0.6)), _p(1e-2, _r(1.0, 0.9, 1.1))], "hnn"
    )
    assert mixed["gain_x"] == [1e-3] and np.isnan(mixed["gain_above"])
    assert "every point from" not in R.rule_sentence(mixed, None)
    none = R.energy_rule(pts[:2], "hnn")
    assert none["gain_x"] == [] and "at none of 2 points" in R.rule_sentence(none, None)


def test_the_energy_effect_and_the_summary():
    pts = [
        {**_p(1e-2, _r(0.7, 0.6, 0.8), "exact", 0.3), "model": "a", "policy": "s", "length": 1},
        {**_p(1e-2, _r(0.85, 0.75, 0.95), "hnn", 0.3), "model": "a", "policy": "s", "length": 1},
        {**_p(1e-3, _r(1.0, 0.9, 1.1), "exact"), "model": "b", "policy": "s", "length": 1},
        {**_p(1e-3, _r(1.0, 0.9, 1.1), "hnn"), "model": "b", "policy": "s", "length": 1},
    ]  # fmt: skip
    effect = R.energy_effect(pts, "exact")
    assert effect["hnn"]["median"] == pytest.approx(0.075)
    assert effect["hnn"]["max"] == pytest.approx(0.15)
    text = R.summary_sentence(pts, "exact")
    assert text.startswith("Over all energies RMSE_q fell by ≥ 20 % at 1 of 4 points")
    # The points with a spread of at least the gain's 0.3: exact's and hnn's at model a.
    assert "spread was at least 0.30, and 1 of the 2 points" in text
    assert "hnn 0.08 (at most 0.15)" in text


def test_the_model_nearest_the_papers_error():
    pts = [{"model": m, "policy": "sinusoidal", "unguided_nmse_q": x}
           for m, x in (("a", 0.5), ("a", 0.2), ("b", 0.01), ("c", 1e-4))]  # fmt: skip
    assert R.nearest_model(pts, 0.0091) == "b" and R.nearest_model(pts, 1.13) == "a"
    assert R.nearest_model(pts, 1.0, policy="gp") is None


class _Perturbed:
    """Samples = the reference with white noise of size (1 + j)·σ on q for request seed
    base + j: candidate j's RMSE_q grows with j, and so does any energy's residual."""

    def __init__(self, reference, base_seed, sigma=0.02):
        self.reference, self.base, self.sigma = reference, base_seed, sigma

    def sample(self, request, guidance=None):
        from hamcheck.types import Trajectories

        j = request.seed - self.base
        noise = np.random.default_rng(request.seed).standard_normal(self.reference.q.shape)
        q = self.reference.q + (1 + j) * self.sigma * noise
        return Trajectories(q, self.reference.p, self.reference.tau, self.reference.dt)


def test_the_ranking_of_candidates_whose_error_is_known():
    """The exact energy orders the candidates as their errors (Spearman 1 within every
    request), the errors are RMSE_q computed directly, and every energy scores the same
    samples."""
    from hamcheck.arms import load as load_arm
    from hamcheck.data import simulate
    from hamcheck.guidance.ranking import rank_samples
    from hamcheck.types import SampleRequest

    arm = load_arm("2dof")
    ref = simulate(arm, "sinusoidal", n=5, length=60, seed=3)
    request = SampleRequest(arm, ref.q[:, 0], ref.p[:, 0], ref.tau, ref.dt, seed=100)
    gen = _Perturbed(ref, 100)

    class Flat:
        def energy(self, q, p):
            return np.zeros(q.shape[:-1])

        def grad(self, q, p):
            return np.zeros_like(q), np.zeros_like(p)

    ranked = rank_samples(gen, request, ref, {"exact": "pinocchio", "flat": Flat()},
                          candidates=3, lag=10)  # fmt: skip
    exact = ranked["exact"]
    assert exact.energies.shape == exact.errors.shape == (3, 5)
    direct = [np.mean(np.sqrt(np.mean((s.q - ref.q) ** 2, axis=1)), axis=1) for s in exact.samples]
    np.testing.assert_allclose(exact.errors, np.stack(direct))
    assert exact.ranking.within == pytest.approx(1.0) and exact.ranking.requests == 5
    # Every energy scores the same samples.
    assert ranked["flat"].samples is exact.samples
    np.testing.assert_array_equal(ranked["flat"].errors, exact.errors)
    assert ranked["flat"].ranking.spread == exact.ranking.spread


def test_the_ranking_refuses_one_candidate():
    from hamcheck.guidance.ranking import rank_samples

    with pytest.raises(InputError, match="at least 2 candidates"):
        rank_samples(None, None, None, {"e": "pinocchio"}, candidates=1)


# ---------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory, no_shipped_checkpoints):
    import torch

    from hamcheck.arms import load as load_arm
    from hamcheck.data import simulate
    from hamcheck.train.diffusion_presets import DPF_PRESETS
    from hamcheck.train.diffusion_training import train_diffusion
    from hamcheck.train.hnn import train_hnn
    from hamcheck.train.presets import get_preset

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("map-models")
    data = simulate("2dof", "sinusoidal", n=6, length=40, seed=0)
    preset = DPF_PRESETS["tiny"]
    train_diffusion(data, preset, root / "dpf.pt", arm="2dof", progress=False, save_at=(1,))
    train_hnn(data, get_preset("hnn", "tiny", epochs=1), seed=0, arm=load_arm("2dof"),
              out=root / "hnn.pt")  # fmt: skip
    torch.set_num_threads(threads)
    return root


def _map_args(root, out, *extra):
    return ["bench", "guidance-map", "--arm", "2dof", "--model", root / "dpf.step1.pt",
            "--model", root / "dpf.pt", "--energy", "exact=pinocchio",
            "--energy", f"hnn={root / 'hnn.pt'}", "--judge", root / "hnn.pt",
            "--paper-energies", "hnn", "--seeds", "1,2", "--n", "2", "--lengths", "12",
            "--policies", "sinusoidal", "--out", out, "--quiet", *extra]  # fmt: skip


@pytest.fixture(scope="module")
def tiny_map(tiny_models, tmp_path_factory):
    import contextlib
    import io

    from hamcheck.cli.main import main

    out = tmp_path_factory.mktemp("map") / "out"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(io.StringIO()):
        try:
            main([str(a) for a in _map_args(tiny_models, out)])
        except SystemExit as exc:
            assert exc.code in (0, None)
    return out, stdout.getvalue(), json.loads((out / "guidance-map.json").read_text())


def test_the_map_has_every_point(tiny_map):
    out, stdout, record = tiny_map
    pts = record["points"]
    # Per model: SNIS under both energies at M 4 and 8, the paper's SNIS under hnn at M 4 and
    # 8, gradient under hnn (the exact energy is not differentiable).
    assert len(pts) == 2 * (2 * 2 + 2 + 1)
    assert {(p["model"], p["step"]) for p in pts} == {("dpf-step1", 1), ("dpf", None)}
    assert {p["setting"] for p in pts} == {"snis", "snis-paper", "gradient"}
    assert all(p["n"] == 4 and p["seeds"] == [1, 2] for p in pts)
    assert all(len(p["rmse_q"]["per_seed"]) == 2 for p in pts)
    assert all(p["verdict"] == R.verdict(p["rmse_q"]) for p in pts)
    snis = [p for p in pts if p["setting"] == "snis"]
    assert all(p["ranking"] is not None and -1 <= p["ranking"]["within"] <= 1 for p in snis)
    assert record["energies"]["exact"]["dH_dp"] == 0.0 and record["energies"]["hnn"]["dH_dp"] > 0
    assert record["paper_regime"]["model"] in ("dpf-step1", "dpf")
    assert len(record["rule_sentences"]) == 2
    for name in ("guidance-map.csv", "guidance-map.md", "guidance-map-2dof.png"):
        assert (out / name).stat().st_size > 0
    with open(out / "guidance-map.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == len(pts)
    assert "**Rule** (SNIS M 4" in stdout and "Claim 1 on" in stdout
    assert record["rule_summary"].startswith("Over all energies RMSE_q fell by ≥ 20 % at ")


def test_a_points_ratio_is_its_runs_ratio_of_medians(tiny_map):
    """RMSE_q guided / unguided of one point, from the run's metrics.csv directly."""
    out, _, record = tiny_map
    p = next(x for x in record["points"] if x["setting"] == "snis" and x["m"] == 8)
    with open(out / "runs" / f"{p['model']}--{p['energy']}--snis" / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    guided = [float(r["rmse_q"]) for r in rows if r["method"] == p["method"]]
    unguided = [float(r["rmse_q"]) for r in rows if r["method"].endswith("(M=1)")]
    assert len(guided) == len(unguided) == 4
    assert p["rmse_q"]["ratio"] == pytest.approx(np.median(guided) / np.median(unguided))
    nmse = [float(r["nmse_q"]) for r in rows if r["method"].endswith("(M=1)")]
    assert p["unguided_nmse_q"] == pytest.approx(np.median(nmse))


def test_a_finished_map_is_only_rebuilt(tiny_map, tiny_models, capsys):
    out, _, record = tiny_map
    before = (out / "runs" / "dpf--hnn--snis" / "metrics.csv").stat().st_mtime_ns
    code, stdout, err = run_main(capsys, *_map_args(tiny_models, out))
    assert code == 0, err
    assert "0 to make" in stdout
    assert (out / "runs" / "dpf--hnn--snis" / "metrics.csv").stat().st_mtime_ns == before
    again = json.loads((out / "guidance-map.json").read_text())
    assert again["points"] == record["points"] and again["seconds"] == record["seconds"]


def test_other_options_are_refused_in_a_maps_folder(tiny_map, tiny_models, capsys):
    out, _, _ = tiny_map
    code, _, err = run_main(capsys, *_map_args(tiny_models, out, "--n", "3"))
    assert code == 2 and "holds a guidance map of other options" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--model", "nope.pt"], "--model nope.pt: no such file"),
        (["--energy", "justaname"], "--energy must look like LABEL=SPEC"),
        (["--energy", "x=missing.pt"], "--energy x=missing.pt: no such file"),
        (["--settings", "snis,annealed"], "unknown setting annealed"),
        (["--policies", "sinusoidal,wobble"], "wobble"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tiny_models, tmp_path, capsys, extra, message):
    code, _, err = run_main(capsys, *_map_args(tiny_models, tmp_path / "m"), *extra)
    assert code == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m").exists()


# ---------------------------------------------------------------------------- committed maps

COMMITTED = (
    Path(__file__).resolve().parent.parent / "docs" / "study-runs" / "guidance-map-2026-12-25"
)


@pytest.mark.slow
def test_each_committed_map_is_what_its_committed_runs_give(tmp_path):
    """The records docs/results.md and results-3dof.md are written from, rebuilt by today's
    code from the runs they came from (every eval's metrics.csv and results.json, the
    rankings and the energies' errors, archived beside them)."""
    import tarfile

    from hamcheck.study.guidance_map import report
    from hamcheck.study.guidance_map.measure import MapSpec

    with tarfile.open(COMMITTED / "runs.tar.xz") as tar:
        tar.extractall(tmp_path, filter="data")
    records = sorted(COMMITTED.glob("guidance-map*.json"))
    assert {r.stem for r in records} >= {"guidance-map-2dof", "guidance-map-3dof"}
    for path in records:
        folder = tmp_path / path.stem
        spec = MapSpec.from_options(json.loads((folder / "map.json").read_text()), progress=False)
        report.build(spec, folder)
        rebuilt = json.loads((folder / "guidance-map.json").read_text())
        committed = json.loads(path.read_text())
        for key in ("points", "energies", "rules", "rule_sentences", "rule_summary",
                    "paper_regime", "seeds", "lengths", "policies"):  # fmt: skip
            assert rebuilt[key] == committed[key], (path.name, key)
        assert [m["label"] for m in rebuilt["models"]] == [m["label"] for m in committed["models"]]


def test_a_second_map_gets_a_page_of_its_own():
    """results.md holds the first map's tables; each later map's rule and claim-1 line stay
    there, its tables go to a page of its own beside it, which the section links to."""
    from hamcheck.study.guidance_map import report

    first = json.loads((COMMITTED / "guidance-map-2dof.json").read_text())
    second = json.loads(json.dumps(first))
    for model in second["models"]:
        model["generator"] = "transformer"

    class Runs:
        arm = "2dof"

        def guidance_maps(self):
            return [first, second]

    lines = report.section(Runs())
    text = "\n".join(lines)
    assert "#### The transformer" in lines
    assert (
        text.count("RMSE_q ratio guided / unguided")
        == len(report.markdown(first, heading=False).split("RMSE_q ratio guided / unguided")) - 1
    )  # the first map's tables only
    link = f"{report.MAPS_DIR}/2dof-guidance-map-transformer.md"
    assert f"]({link})" in text and second["rule_summary"] in text
    pages = report.map_pages(Runs())
    assert list(pages) == ["2dof-guidance-map-transformer.md"]
    assert report.markdown(second, heading=False) in pages["2dof-guidance-map-transformer.md"]
