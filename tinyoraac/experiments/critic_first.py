"""A speed trick of the sweep: the critic-first phase trained once for the runs that differ only in distortion.

With ``critic_first`` = N > 0 (``agent.PerturbationConfig``) the first N updates of an O-RAAC-family run step the
critic and the VAE only. The distortion enters an update only through the actor's loss (eq. 5, 6) and BCQ's
best of n (``n_action_samples`` > 1), so through those N updates O-RAAC_0.1, O-RAAC_0.25, O-RAAC_CPW and O-D4PG of
one dataset, seed and settings draw the same numbers and hold the same networks, bit for bit
(``tests/components/test_oraac.py``). The sweep therefore trains the phase once, for the first run of each such
group (its *lead*), and starts the others from the lead's checkpoint at step N, written into their own folders
with their own config: each then resumes as from its own checkpoint. Every run's files and numbers are those of
the run alone (``tests/end_to_end/test_critic_first.py``); on the recipe of docs/critic.md (6,000 of 12,000
updates critic-first) a pair of O-RAAC_0.1 and O-D4PG costs about a fifth less.

``twins(jobs)`` finds the groups among fresh runs (no checkpoint yet); ``share(group)`` trains the lead's phase
and forks it. ``table.sweep`` does both before the runs themselves (``share_critic_first``, on by default).
"""
from __future__ import annotations

import json
from pathlib import Path

from .. import data, distortions
from ..training import checkpoint
from ..utils import write_json
from . import offline


def _shareable(cfg: offline.OfflineConfig) -> bool:
    """A run whose first updates ignore its distortion: a critic-first phase, one b ~ VAE(s) per target."""
    agent = cfg.agent
    return (agent is not None and getattr(agent, "critic_first", 0) > 0 and hasattr(agent, "distortion")
            and getattr(agent, "n_action_samples", 1) == 1)


def twins(jobs: list) -> list:
    """The groups of ``jobs`` ((OfflineConfig, folder) each) that are one run through their critic-first phase:
    the same run but for the distortion (at least two distortions; the algorithm's name aside, which for O-D4PG
    only names the neutral distortion), none of them started (no checkpoint)."""
    groups: dict = {}
    for cfg, folder in jobs:
        if not _shareable(cfg) or checkpoint.exists(folder) or (Path(folder) / "results.json").exists():
            continue
        key = {**cfg.to_dict(), "algo": type(cfg.agent).__qualname__}   # O-D4PG is O-RAAC with β(u) = u
        key["agent"] = {**key["agent"], "distortion": None}              # everything but the distortion
        groups.setdefault(json.dumps(key, sort_keys=True, default=str), []).append((cfg, folder))
    return [g for g in groups.values() if len({distortions.label(c.agent.distortion) for c, _ in g}) > 1]


def share(group: list, dataset: dict | None = None, checkpoint_every: int = 1000) -> str:
    """Train the critic-first phase of ``group[0]`` (its ``critic_first`` updates, in its folder) and write its
    checkpoint into the folders of the others, each with its own config and run.json; returns a log line."""
    (lead, lead_out), others = group[0], group[1:]
    ds = dataset if dataset is not None else data.load(lead.dataset, size=lead.data_size, seed=lead.data_seed)
    run = offline.training_run(lead, lead_out, ds, checkpoint_every, resume=False)
    run.total = lead.agent.critic_first                 # stop after the phase: finish() saves the checkpoint there
    run.train(name=f"{lead.label} (critic first, for {len(group)} rows)")
    tree, meta = checkpoint.load_raw(lead_out)
    for cfg, out in others:
        Path(out).mkdir(parents=True, exist_ok=True)
        write_json(Path(out) / "run.json", cfg.to_dict())
        checkpoint.save_raw(out, tree, {**meta, "config": checkpoint.jsonable(cfg.agent.to_dict())})
    return (f"{lead.dataset} seed {lead.seed}: the critic-first phase ({lead.agent.critic_first:,} updates) once "
            f"for {', '.join(cfg.label for cfg, _ in group)}")
