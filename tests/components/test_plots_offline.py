"""The offline figures (plots/offline.py, table.write_figures, benchmarks/make_figures.py) and the counts behind the
risk histograms (training/evaluate.risk_histogram): values beyond the range are counted, not drawn as spikes; the
risk figure is a grid; every panel has a title and axis labels; legends cover no panel."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from tinyoraac.experiments import table
from tinyoraac.plots import close
from tinyoraac.plots import offline as plots_offline
from tinyoraac.training.evaluate import risk_histogram

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ["halfcheetah-medium", "halfcheetah-expert", "hopper-medium", "hopper-expert", "walker2d-medium",
            "walker2d-expert"]


def tiny_dataset(n=2000, seed=0, two_sided=False):
    rng = np.random.default_rng(seed)
    x = rng.normal(1.0, 0.5, n)                                               # the risk variable of next states
    rewards_bar = rng.normal(1.0, 0.1, n).astype(np.float32)
    risky = x > 1.5
    ends = np.zeros(n, bool)
    ends[99::100] = True
    return {"next_observations": np.stack([rng.normal(size=n), x], 1).astype(np.float32),
            "metadata": {"name": "toy", "risk": {"index": 1, "threshold": 1.5, "two_sided": two_sided,
                                                 "name": "forward velocity"}},
            "risky": risky, "rewards_bar": rewards_bar, "rewards": rewards_bar - 5.0 * risky,
            "terminals": np.zeros(n, bool), "timeouts": ends}


def test_risk_histogram_counts_the_values_beyond_its_range():
    ds = tiny_dataset()
    obs = np.full((3, 6, 2), np.nan, np.float32)                               # 3 episodes, NaN after their end
    obs[:, :, 1] = [[0, -50, 1.0, 1.2, 50, 60], [0, 1.1, 1.3, np.nan, np.nan, np.nan], [0, 99, -99, 1.0, 2.0, 0.5]]
    h = risk_histogram(ds, obs)
    lo, hi = h["edges"][0], h["edges"][-1]
    x = obs[:, 1:, 1].ravel()
    x = x[np.isfinite(x)]                                                      # 12 visited states
    assert h["policy_outside"] == [int(np.sum(x < lo)), int(np.sum(x > hi))] == [2, 3]
    # the bins are what they were (edge bins hold the values beyond them): results.json files stay comparable
    assert np.array_equal(h["policy"], np.histogram(np.clip(x, lo, hi), h["edges"])[0])
    assert sum(h["policy"]) == x.size                                          # sum(bins) = finite values
    inside, beyond = plots_offline._in_range(h["policy"], h["policy_outside"])
    assert np.array_equal(inside, np.histogram(x[(x >= lo) & (x <= hi)], h["edges"])[0])
    assert inside.sum() + beyond == x.size
    d = ds["next_observations"][:, 1]
    assert h["data_outside"] == [int(np.sum(d < lo)), int(np.sum(d > hi))] and sum(h["data_outside"]) > 0
    assert sum(h["data"]) == d.size
    assert "policy_outside" not in risk_histogram(ds)                          # no rollouts: data only


def fake_runs(outside=True, seeds=(0, 1)):
    """``{dataset: {row: [results]}}`` as ``table.load_runs`` gives, made up: a curve per seed, a histogram."""
    ds = tiny_dataset()
    runs = {}
    for k, name in enumerate(DATASETS):
        rows = {}
        for j, row in enumerate(("O-RAAC_0.1", "O-D4PG", "VAE")):
            rows[row] = []
            for s in seeds:
                obs = np.random.default_rng(10 * k + s).normal(1.0 + j, 1.0, (2, 11, 2))
                h = risk_histogram(ds, obs)
                if not outside:
                    h.pop("policy_outside"), h.pop("data_outside")
                evals = [{"step": 100 * (i + 1), "cvar_0.1": float(i + s + j), "mean": float(2 * i + s), "n": 20}
                         for i in range(5)]
                rows[row].append({"config": {"seed": s}, "evals": evals, "risk_histogram": h,
                                  "selected": {"cvar_0.1": 1.0 + j, "mean": 3.0}})
        rows["Behavior"] = [{"config": {"seed": s}, "selected": {"cvar_0.1": -4.0 + s, "mean": 7.0}} for s in seeds]
        runs[name] = rows
    return runs


def labelled(fig):
    """Every visible panel has a title and both axis labels."""
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert axes
    for ax in axes:
        assert ax.get_title() and ax.get_xlabel() and ax.get_ylabel(), (ax.get_title(), ax.get_xlabel())
    return axes


def legend_clear(fig):
    """The figure's legend lies outside every panel (so it covers no data), and it is in the saved figure."""
    fig.canvas.draw()
    (legend,) = fig.legends
    box = legend.get_window_extent()
    for ax in fig.axes:
        if ax.get_visible():
            assert not box.overlaps(ax.get_window_extent()), ax.get_title()
    return [t.get_text() for t in legend.get_texts()]


def test_risk_histograms_are_a_grid_without_edge_spikes(tmp_path):
    runs = fake_runs()
    fig = plots_offline.risk_histograms(runs, path=tmp_path / "risk.png")
    axes = labelled(fig)
    assert len(axes) == 6                                                      # one panel per dataset
    assert len({round(ax.get_position().y0, 3) for ax in axes}) == 3           # 3 rows × 2 columns
    assert len({round(ax.get_position().x0, 3) for ax in axes}) == 2
    texts = legend_clear(fig)
    assert "behaviour data" in texts and "safe region" in texts
    assert all("forward velocity (m/s)" in ax.get_xlabel() for ax in axes)     # the variable with its unit
    ax, first = axes[0], runs[DATASETS[0]]["O-RAAC_0.1"]
    h = first[0]["risk_histogram"]
    counts = sum(s["risk_histogram"]["policy"] for s in first)
    beyond = sum(sum(s["risk_histogram"]["policy_outside"]) for s in first)
    assert beyond > 0
    width = np.diff(h["edges"])
    (line,) = [l for l in ax.get_lines() if l.get_color() == "tab:blue"]
    expect = (counts[-1] - sum(s["risk_histogram"]["policy_outside"][1] for s in first)) / counts.sum() / width[-1]
    assert np.isclose(line.get_ydata()[-1], expect)                            # taken out of the edge bin
    assert f"O-RAAC_0.1 {100 * beyond / counts.sum():.1f} %" in ax.get_title()
    assert "beyond the range" in ax.get_title()
    close(fig)
    assert (tmp_path / "risk.png").stat().st_size > 10_000
    old = plots_offline.risk_histograms(fake_runs(outside=False))            # results.json made before the counts
    assert all("edge bins include the values beyond the range" in ax.get_title() for ax in labelled(old))
    close(old)


def test_learning_curves_label_their_bands_and_draw_the_behaviour():
    runs = fake_runs(seeds=(0, 1, 2))
    runs["walker2d-expert"]["O-D4PG"] = runs["walker2d-expert"]["O-D4PG"][:1]  # an unfinished sweep
    fig = plots_offline.learning_curves(runs)
    axes = labelled(fig)
    assert len(axes) == 12
    assert "±1 std over seeds" in fig._suptitle.get_text()
    texts = legend_clear(fig)
    assert texts == ["O-RAAC_0.1 (3 seeds)", "O-D4PG (1–3 seeds)", "VAE (3 seeds)",
                     "behaviour policy (dataset estimate)"]
    assert "20 episodes" in axes[0].get_ylabel() and axes[0].get_xlabel() == "gradient steps"
    flat = [l for l in axes[0].get_lines() if len(set(l.get_ydata())) == 1 and l.get_linestyle() == "--"]
    assert [l.get_ydata()[0] for l in flat] == [pytest.approx(-3.0)]          # the behaviour: mean over its seeds
    assert "O-D4PG 1" in axes[-1].get_title()                                 # fewer seeds here: said so
    close(fig)


def test_lambda_ablation_explains_its_error_bars():
    fig = plots_offline.lambda_ablation({"hopper-medium": {0.1: [1.0, 3.0], 0.5: [-2.0]}})
    (ax,) = labelled(fig)
    assert "mean ± 1 std over seeds" in ax.get_title()
    assert legend_clear(fig) == ["hopper-medium (1–2 seeds)", "each seed (colour of its dataset)"]
    assert not [l for l in ax.get_lines() if l.get_linestyle() == "--"]      # no behaviour given: no line
    close(fig)
    fig = plots_offline.lambda_ablation({"hopper-medium": {0.1: [1.0], 0.5: [-2.0]}})   # one seed: no std promised
    (ax,) = labelled(fig)
    assert "one seed per point" in ax.get_title() and "std" not in ax.get_title()
    close(fig)


def test_lambda_ablation_draws_each_datasets_behaviour_in_its_colour():
    points = {"hopper-medium": {0.1: [1.0, 3.0]}, "halfcheetah-medium": {0.1: [5.0], 0.5: [4.0]}}
    fig = plots_offline.lambda_ablation(points, reference={"halfcheetah-medium": 7.5})
    (ax,) = labelled(fig)
    dashed = [l for l in ax.get_lines() if l.get_linestyle() == "--" and len(l.get_ydata())]
    assert [(l.get_ydata()[0], l.get_color()) for l in dashed] == [(7.5, "C1")]   # the second dataset's colour
    assert legend_clear(fig)[-1] == "behaviour policy, dataset estimate (colour of its dataset)"
    close(fig)


def test_learning_curves_mark_each_seeds_selected_checkpoint_and_sit_two_datasets_to_a_row(tmp_path):
    runs = fake_runs(seeds=(0, 1))
    for rows in runs.values():
        for s in rows["O-RAAC_0.1"]:
            s["selected"]["step"] = 300 + 100 * s["config"]["seed"]      # seeds 0 and 1: steps 300 and 400
    fig = plots_offline.learning_curves(runs, path=tmp_path / "curves.png")
    axes = labelled(fig)
    assert len({round(ax.get_position().y0, 3) for ax in axes}) == 3          # 6 datasets: 3 rows of 2 × 2
    marks = [l for l in axes[0].get_lines() if l.get_marker() == "v"]
    assert len(marks) == 1 and list(marks[0].get_xdata()) == [300, 400]      # on the CVaR_0.1 curve
    mean_curve = np.mean([[e["cvar_0.1"] for e in s["evals"]] for s in runs[DATASETS[0]]["O-RAAC_0.1"]], 0)
    assert list(marks[0].get_ydata()) == [mean_curve[2], mean_curve[3]]
    assert legend_clear(fig)[-1].startswith("the selected checkpoints")
    close(fig)


def test_learning_curves_of_one_seed_do_not_promise_a_band():
    fig = plots_offline.learning_curves(fake_runs(seeds=(0,)))
    assert "one seed per curve" in fig._suptitle.get_text() and "std" not in fig._suptitle.get_text()
    close(fig)


def test_gaussian_and_dataset_figures_are_labelled():
    rng = np.random.default_rng(0)
    G = rng.normal(0, 1, 50)
    q = {f"{t:g}": float(np.quantile(G, t)) for t in (0.1, 0.5, 0.9)}
    dist = {"returns": G, "gamma": 0.9, "ks": 0.1, "grid": {"x": np.linspace(-4, 4, 50), "pdf": np.ones(50) / 8},
            "gaussian": {"cvar_0.1": -1.7, "quantiles": q}, "empirical": {"cvar_0.1": -1.8, "skewness": 0.0,
                                                                         "quantiles": q}}
    for fig in (plots_offline.gaussian_vs_empirical(dist, "toy"), plots_offline.dataset_risk(tiny_dataset())):
        assert len(labelled(fig)) == 2
        legend_clear(fig)
        close(fig)
    fig = plots_offline.dataset_risk(tiny_dataset())
    assert fig.axes[0].get_xlabel() == "forward velocity (m/s)"               # the risk variable with its unit
    close(fig)


def test_learning_curves_leave_no_empty_band_under_the_title():
    fig = plots_offline.learning_curves({"hopper-medium": fake_runs()["hopper-medium"]})
    fig.canvas.draw()
    top = max(ax.get_tightbbox().y1 for ax in fig.axes if ax.get_visible())  # the panels' titles, in pixels
    title = fig._suptitle.get_window_extent().y0
    assert 0 <= title - top < 0.4 * fig.dpi, (title, top)      # under 0.4 inch between them (it was 0.6)
    close(fig)


def test_write_figures_names_and_separates_the_lambda_rows(tmp_path, monkeypatch):
    jobs = table.make_jobs(["hopper-medium"], ["O-RAAC_0.1", "O-D4PG"], 2, tmp_path, lambdas=(0.1, 0.25))
    runs = fake_runs()["hopper-medium"]
    for row, cfg, folder in jobs:
        folder.mkdir(parents=True, exist_ok=True)
        res = dict(runs[row][cfg.seed], selected={"cvar_0.1": 10.0 * (row == "O-D4PG") + cfg.agent.lam, "mean": 0.0})
        (folder / "results.json").write_text(json.dumps(res, default=lambda a: np.asarray(a).tolist()))
    paths = table.write_figures(jobs, tmp_path / "figs", prefix="offline_")
    assert [p.name for p in paths] == ["offline_learning_curves.png", "offline_lambda_ablation.png"]
    assert all(p.exists() for p in paths)
    drawn = {}
    monkeypatch.setattr(plots_offline, "lambda_ablation", lambda series, path, title, reference: drawn.update(
        series=series, title=title, reference=reference))
    table.write_figures(jobs, tmp_path / "figs")
    # one series per (row, dataset): O-D4PG's λ runs are not mixed into O-RAAC's
    assert drawn["series"] == {"hopper-medium O-RAAC_0.1": {0.1: [0.1, 0.1], 0.25: [0.25, 0.25]},
                               "hopper-medium O-D4PG": {0.1: [10.1, 10.1], 0.25: [10.25, 10.25]}}
    assert "O-RAAC_0.1, O-D4PG" in drawn["title"]
    assert drawn["reference"] == {}                   # no Behavior row among the jobs: no reference line
    behaviour = table.make_jobs(["hopper-medium"], ["Behavior"], 2, tmp_path)
    for row, cfg, folder in behaviour:
        folder.mkdir(parents=True, exist_ok=True)
        res = dict(runs["Behavior"][cfg.seed], selected={"cvar_0.1": 1.0 + 2 * cfg.seed, "mean": 0.0})
        (folder / "results.json").write_text(json.dumps(res, default=lambda a: np.asarray(a).tolist()))
    table.write_figures(jobs + behaviour, tmp_path / "figs")
    assert drawn["reference"] == {"hopper-medium O-RAAC_0.1": 2.0, "hopper-medium O-D4PG": 2.0}  # mean of 1, 3


def test_make_figures_reads_a_sweep_and_writes_only_its_output(tmp_path):
    spec = importlib.util.spec_from_file_location("make_figures", ROOT / "benchmarks" / "make_figures.py")
    make_figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_figures)
    sweep, out = tmp_path / "sweep", tmp_path / "out"
    runs = fake_runs()
    for name in ("hopper-medium", "walker2d-expert"):
        for row, seeds in runs[name].items():
            for s, res in enumerate(seeds):
                folder = sweep / name / row / f"seed{s}"
                folder.mkdir(parents=True)
                (folder / "results.json").write_text(json.dumps(res, default=lambda a: np.asarray(a).tolist()))
    (sweep / "walker2d-expert" / "O-D4PG" / "seed2").mkdir()                  # a run still training
    before = sorted(p for p in sweep.rglob("*"))
    assert make_figures.main([str(sweep), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["offline_learning_curves.png", "offline_risk_histograms.png"]
    assert sorted(p for p in sweep.rglob("*")) == before                      # the sweep is only read


def test_make_figures_draws_the_lambda_ablation_of_a_sweeps_lam_runs(tmp_path):
    spec = importlib.util.spec_from_file_location("make_figures", ROOT / "benchmarks" / "make_figures.py")
    make_figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_figures)
    sweep, out = tmp_path / "sweep", tmp_path / "out"
    seeds = fake_runs()["hopper-medium"]["O-RAAC_0.1"]
    for sub in ("", "lam1/"):                            # the default λ's runs, and λ = 1's beside them
        for s, res in enumerate(seeds):
            folder = sweep / "hopper-medium" / "O-RAAC_0.1" / f"{sub}seed{s}"
            folder.mkdir(parents=True)
            (folder / "results.json").write_text(json.dumps(res, default=lambda a: np.asarray(a).tolist()))
    assert make_figures.main([str(sweep), "--out", str(out)]) == 0
    assert "offline_lambda_ablation.png" in {p.name for p in out.iterdir()}
