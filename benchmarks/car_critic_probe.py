"""Can the car's IQN critic learn the speed limit's cliff? Policy evaluation with n-step targets (issue #3).

RAAC needs its critic to see that a car above v = 1 is fined on every remaining step. This probe takes the
actor out of the question: it evaluates one fixed policy, *coasting* (a = 0 after the first action), whose exact
return distribution ``tinyoraac.experiments.car_exact`` enumerates, from data that covers the whole state space
(20,000 uniform (x, v, a) with x ∈ [0, 2.4], v ∈ [0, 1.6], a ∈ [−1, 1]). The critic is the car's (d = 64,
``critic.init_critic``), trained with the quantile Huber loss (paper eq. 2–4, κ = 1 reward unit), Adam and a
Polyak target (μ = 0.05), as in ``tinyoraac.training.online``. The only thing that changes is the target:

    n = 1    r_t + γ Z'(s_{t+1}, 0; τ')                         (the paper's 1-step TD, RAAC's and D4PG's)
    n        Σ_{k<n} γ^k r_{t+k} + γ^n Z'(s_{t+n}, 0; τ')       (on-policy n-step: the first action, then coasting)
    n = 400  the Monte-Carlo return (every episode ends within 400 steps: supervised quantile regression)

Fines are redrawn (B ~ Bernoulli(0.2) per fined step) every time a transition is sampled. It prints, at x = 0.6
and first action a = 0, the learned and the exact mean and CVaR_0.1 against v, and the CVaR drop from v = 0.95
to v = 1.05 (exactly 150 reward units: a coasting car above the limit is fined on each of its ~18 steps).

    python benchmarks/car_critic_probe.py                 # n = 1, 5, 20, 400; 20,000 updates each, ~1 min per n
    python benchmarks/car_critic_probe.py --n 1 --updates 5000
"""
import argparse
import os
import time

from tinyoraac.lib import process

process.start()  # before NumPy is imported; a thread count the user set is kept
import numpy as np  # noqa: E402
from autograd import grad  # noqa: E402

from tinyoraac import critic, metrics, nn  # noqa: E402
from tinyoraac.experiments import car_exact  # noqa: E402
from tinyoraac.envs import car as car_env  # noqa: E402

GAMMA, SCALE, KAPPA, PENALTY, P_FINE = 0.99, 0.01, 0.01, car_env.FINE, car_env.FINE_PROB
V_GRID = (0.8, 0.95, 1.0, 1.05, 1.1, 1.3)
S_MEAN = np.array([1.25, 1.0], np.float32)  # the state scaling of the figures in docs/car.md
S_STD = np.array([1.25, 1.0], np.float32)   # (car.S_STD now scales v ten times finer)


def coast(x: float, v: float) -> float:
    """The evaluated policy: a = 0."""
    return 0.0


def transitions(rng, M: int, n: int) -> dict:
    """M uniform (s, a) and their n-step continuation under coasting: fine-free return, fined-step discounts."""
    X, V, A = rng.uniform(0, 2.4, M), rng.uniform(0, 1.6, M), rng.uniform(-1, 1, M)
    base, fined, X2, V2, disc = np.zeros(M), [], np.zeros(M), np.zeros(M), np.zeros(M)
    for i in range(M):
        x, v, a, g, w = X[i], V[i], A[i], 1.0, []
        for _ in range(n):
            if v > car_env.SPEED_LIMIT:
                w.append(g)                               # the fine of this step, discounted by γ^k
            x, v = car_env.dynamics(x, v, a)
            base[i] += g * car_env.STEP_REWARD
            g, a = g * GAMMA, 0.0
            if x >= car_env.GOAL:
                base[i] += g / GAMMA * car_env.GOAL_REWARD
                g = 0.0                                   # terminal: no bootstrap
                break
        fined.append(np.array(w)); X2[i], V2[i], disc[i] = x, v, g
    scale = lambda x, v: ((np.stack([x, v], -1) - S_MEAN) / S_STD).astype(np.float32)   # (M, 2)
    return {"s": scale(X, V), "a": A[:, None].astype(np.float32), "s2": scale(X2, V2), "base": base,
            "fined": fined, "disc": disc}


def train(rng, data: dict, updates: int, d: int = 64, B: int = 64, N: int = 16, mu: float = 0.05, lr: float = 1e-3):
    params = critic.init_critic(rng, 2, 1, d=d)
    target = nn.tree_map(np.copy, params)
    opt, g = nn.Adam(params, lr), grad(critic.critic_loss)
    a2 = np.zeros((B, 1), np.float32)                                    # the evaluated policy: coasting
    for _ in range(updates):
        idx = rng.integers(0, len(data["base"]), B)                      # (B,)
        fines = np.array([(rng.random(data["fined"][i].size) < P_FINE) @ data["fined"][i] for i in idx])
        r = SCALE * (data["base"][idx] - PENALTY * fines)                 # (B,) n-step return, scaled
        z2 = critic.critic(target, data["s2"][idx], a2, rng.random((B, N)).astype(np.float32))   # (B, N')
        y = (r[:, None] + data["disc"][idx][:, None] * z2).astype(np.float32)   # (B, 1) + (B, 1)·(B, N')
        tau = rng.random((B, N)).astype(np.float32)
        opt.step(params, g(params, data["s"][idx], data["a"][idx], tau, y, KAPPA))
        nn.polyak(target, params, mu)
    return params


def report(params, x: float = 0.6) -> dict:
    tau = ((np.arange(64) + 0.5) / 64).astype(np.float32)[None]          # (1, 64) midpoints
    rows = {}
    for v in V_GRID:
        s = ((np.array([[x, v]]) - S_MEAN) / S_STD).astype(np.float32)
        z = critic.critic(params, s, np.zeros((1, 1), np.float32), tau)[0] / SCALE   # (64,) reward units
        ex = car_exact.stats(coast, x, v, first=0.0, gamma=GAMMA)
        rows[v] = {"mean": z.mean(), "cvar": metrics.cvar(z, 0.1),       # 64 equal-weight quantiles: Acerbi
                   "exact_mean": ex["mean"], "exact_cvar": ex["cvar"]}
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="*", default=[1, 5, 20, 400], help="n of the n-step targets")
    p.add_argument("--updates", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}; x = 0.6, first action 0, then coasting")
    for n in a.n:
        rng = np.random.default_rng(a.seed)
        t = time.time()
        rows = report(train(rng, transitions(rng, 20_000, n), a.updates))
        print(f"\nn = {n} ({a.updates} updates, {time.time() - t:.0f} s)")
        print("  v              " + "".join(f"{v:>8g}" for v in V_GRID))
        for key, name in (("mean", "learned mean"), ("exact_mean", "exact mean"), ("cvar", "learned CVaR"),
                          ("exact_cvar", "exact CVaR")):
            print(f"  {name:15s}" + "".join(f"{rows[v][key]:8.0f}" for v in V_GRID))
        drop = rows[0.95]["cvar"] - rows[1.05]["cvar"]
        print(f"  CVaR_0.1 drop from v = 0.95 to 1.05: learned {drop:.0f}, exact "
              f"{rows[0.95]['exact_cvar'] - rows[1.05]['exact_cvar']:.0f}")


if __name__ == "__main__":
    main()
