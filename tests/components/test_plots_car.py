"""The car's figures (plots/car.py) tell the seeds apart: a shade and a line style per seed, named in a legend;
seeds with identical trajectories share one line and say so; the return histograms say they pool the seeds and
keep their legend off the bars."""
import numpy as np
import pytest
from matplotlib.colors import to_rgba

from tinyoraac.metrics import cvar
from tinyoraac.plots import car as plots_car
from tinyoraac.plots import close


def drive(throttle, steps=30, dt=0.1):
    """A made-up car trajectory: constant throttle then coasting; obs (L+1, 2) = (x, v), actions (L, 1)."""
    x, v, obs, act = 0.0, 0.0, [(0.0, 0.0)], []
    for t in range(steps):
        a = throttle if t < 10 else 0.0
        v += a * dt
        x += v * dt
        obs.append((x, v))
        act.append([a])
    return np.array(obs), np.array(act)


def line_looks(ax):
    """(colour, line style) of the labelled lines of ``ax``."""
    return [(to_rgba(l.get_color()), str(l.get_linestyle())) for l in ax.get_lines()
            if not l.get_label().startswith("_")]


def test_trajectories_name_every_seed_and_merge_identical_ones():
    same = drive(1.0)
    trajs = {"RAAC": {0: drive(1.0), 1: drive(0.7), 4: drive(0.5)}, "D4PG": {0: same, 1: same, 2: same}}
    fig = plots_car.trajectories(trajs)
    top = fig.axes[:2]                                                          # row 0: position, one per algorithm
    labels = [t.get_text() for t in top[0].get_legend().get_texts()]
    assert labels == ["seed 0", "seed 1", "seed 4"]                             # the seeds' own numbers
    looks = line_looks(top[0])
    assert len(set(looks)) == 3                                                 # three lines told apart
    assert len({c for c, _ in looks}) == 3 and len({s for _, s in looks}) == 3  # by shade and by style
    assert [t.get_text() for t in top[1].get_legend().get_texts()] == ["seeds 0, 1, 2 (identical)"]
    assert len(top[1].get_lines()) == 2                                         # one line and the goal
    close(fig)
    fig = plots_car.trajectories({"WCPG": [drive(1.0), drive(0.3)]})            # a list: seeds 0, 1
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["seed 0", "seed 1"]
    close(fig)


def test_return_histograms_say_they_pool_the_seeds_and_keep_the_legend_off_the_bars():
    rng = np.random.default_rng(0)
    per_seed = [rng.choice([40.0, 20.0], 200, p=[0.9, 0.1]), rng.choice([60.0, -10.0], 200, p=[0.8, 0.2])]
    fig = plots_car.return_histograms({"RAAC": per_seed, "D4PG": rng.normal(80, 3, 400)})
    pooled = np.concatenate(per_seed)
    title = fig.axes[0].get_title()
    assert "2 seeds pooled, 400 episodes" in title
    assert f"mean {pooled.mean():.1f}" in title and f"{cvar(pooled, 0.1):.1f}" in title
    assert "pooled" not in fig.axes[1].get_title()                              # one array: nothing pooled
    assert all(ax.get_legend() is None for ax in fig.axes)                      # no legend over any bars
    assert [t.get_text() for t in fig.legends[0].get_texts()][0] == "mean (pooled)"
    assert fig.axes[0].get_xlim() == fig.axes[1].get_xlim()                    # one return axis: comparable
    close(fig)


def test_the_choice_marks_each_policys_exact_mean_and_cvar():
    """Full throttle's return 140 − 25·Bin(12, 0.2) (mean 80, CVaR_0.1 15.9 by the pmf) against holding the limit
    (70 for sure): the lines sit at those values and the titles give them."""
    from math import comb
    k = np.arange(13)
    pmf = np.array([comb(12, j) * 0.2 ** j * 0.8 ** (12 - j) for j in k])
    full = (140.0 - 25.0 * k[::-1], pmf[::-1])                                  # ascending returns
    sample = np.random.default_rng(0).choice(full[0], 400_000, p=full[1])      # an independent Monte Carlo
    fig = plots_car.the_choice({"full throttle": full, "hold v = 1": (np.array([70.0]), np.array([1.0]))})
    (mean_line, cvar_line), hold = fig.axes[0].get_lines()[:2], fig.axes[1].get_lines()[:2]
    assert abs(mean_line.get_xdata()[0] - 80.0) < 1e-9
    assert abs(cvar_line.get_xdata()[0] - cvar(sample, 0.1)) < 0.3 and "CVaR$_{0.1}$ 15.9" in fig.axes[0].get_title()
    assert [line.get_xdata()[0] for line in hold] == [70.0, 70.0]
    assert fig.axes[0].get_xlim() == fig.axes[1].get_xlim()
    close(fig)


def test_quantile_functions_give_each_seed_its_shade_learned_solid_and_empirical_dashed():
    tau = (np.arange(32) + 0.5) / 32
    rng = np.random.default_rng(1)
    curves = {"RAAC": {"tau": tau, "learned": np.stack([tau * 10, tau * 20, tau * 30]), "seeds": [0, 1, 2],
                       "empirical": rng.normal(size=(3, 100))},
              "WCPG": {"tau": tau, "learned": tau[None] * 5, "empirical": rng.normal(size=(1, 50)),
                       "gaussian": True}}
    fig = plots_car.quantile_functions(curves)
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert len(lines) == 6
    for learned, empirical in zip(lines[::2], lines[1::2]):                     # per seed: same shade
        assert learned.get_color() == empirical.get_color()
        assert learned.get_linestyle() == "-" and empirical.get_linestyle() == "--"
    assert len({tuple(l.get_color()) for l in lines[::2]}) == 3
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["seed 0", "seed 1", "seed 2"]
    assert "Gaussian" in fig.axes[1].get_title()
    np.testing.assert_allclose(lines[1].get_ydata(), np.quantile(curves["RAAC"]["empirical"][0], tau,
                                                                 method="inverted_cdf"))
    close(fig)


@pytest.mark.parametrize("n", [1, 5])
def test_seed_looks_are_distinct(n):
    looks = plots_car._seed_looks("RAAC", 0, n)
    assert len(looks) == n and len({(tuple(l["color"]), str(l["ls"])) for l in looks}) == n


def test_policy_trace_panels_say_what_they_show():
    v = np.linspace(0.0, 1.6, 9)
    rows = [{"env_step": t, "policy": list(np.tanh(v - t / 1000)), "total_steps": 34, "risky_steps": 0}
            for t in (1000, 2000, 3000)]
    fig = plots_car.policy_trace({"RAAC": {"0": rows, "3": rows}, "D4PG": {"0": rows}}, v, x=1.0)
    panels = [ax for ax in fig.axes if ax.get_images()]
    assert [ax.get_title() for ax in panels] == ["RAAC, seed 0\nfinal: 34 time points, 0 risky",
                                                 "RAAC, seed 3\nfinal: 34 time points, 0 risky",
                                                 "D4PG, seed 0\nfinal: 34 time points, 0 risky"]
    assert panels[0].get_ylabel() == "speed v (at x = 1)"
    assert "brake" in fig.axes[-1].get_ylabel() and "speed limit" in fig._suptitle.get_text()
    np.testing.assert_allclose(panels[0].get_images()[0].get_array(), np.array([r["policy"] for r in rows]).T)
    close(fig)
