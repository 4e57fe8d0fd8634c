"""The checks of the properties a distortion is asked to have (the ``design`` assignment; ``behaviour`` for cvar too).

All read the records of the grader's calls (``solution.Observed``), at the defaults unless said:

* ``risk_averse``  E_u[β(u)] ≤ ``max_mean`` (assignment.json: 0.45), by the midpoint rule on the 10,000 u_i =
  (i + ½)/10,000. Why this is "more weight on the low quantiles than the mean, by a margin": with G the CDF of
  the levels τ = β(u) the actor looks at, 0.5 − E[τ] = ∫_0^1 (G(t) − t) dt, the actor's weight below a level t
  minus the mean's (t), averaged over t. The check asks it to be at least 0.5 − max_mean = 0.05.
* ``parameter``    (design) some numeric keyword parameter, at some value tried around its default at which
  β meets the contract, changes τ by more than ``MIN_CHANGE`` on at least ``MIN_SHARE`` of the 301 u of
  ``points64``: over a range of u, not at a point.
* ``behaviour``    O-RAAC trained offline on the risky bandit (``bandit.py``) with β̂, the solution's τ on the
  10,002 u of ``fine64`` linearly interpolated (built here, from those numbers), chooses the expected action on
  every seed of ``SEEDS``; it stops at the first seed that does not, and is not run after a failed ``reference``.
* ``report``       ``design_report.md`` next to the solution: the template's marker removed, its sections
  "Definition" and "What it does" written (at least ``MIN_WORDS`` words each of the student's own), the values
  of E_u[β(u)] and P_u(β(u) < 0.1) it states within ``REPORT_TOL`` of the grader's, the car table's rows
  neutral, cvar:0.1 and mine filled with four numbers each. Then it is **to be read by the teacher**: the
  grader cannot judge the reasoning, so the check never reports "passed".
"""
from __future__ import annotations

import re
import time

import numpy as np

from . import bandit
from .contract import faults
from .solution import MIN_CHANGE, MIN_SHARE, Fail, label

SEEDS = (0, 1)                      # the behaviour check's training seeds (data and agent)
MIN_WORDS, REPORT_TOL = 30, 0.01
PLACEHOLDER = "YOUR REPORT HERE"
SECTIONS = ("Definition", "On the car", "What it does")
TABLE_ROWS = ("neutral", "cvar:0.1", "mine")


def _fine(obs, fn: str, kwargs: dict) -> tuple[np.ndarray, np.ndarray]:
    """(u, τ) on the fine grid; Fail when that call gave no usable τ."""
    tau = obs.values(fn, kwargs, "fine64")
    if tau is None or not np.all(np.isfinite(tau)):
        raise Fail(f"{label(fn, kwargs)} gave no usable τ on the fine grid of u (see the contract check)")
    return obs.plan.inputs["fine64"], tau


def measures(obs, fn: str) -> dict:
    """E_u[β(u)] and P_u(β(u) < 0.1) at the defaults, on the 10,000 midpoints of the fine grid."""
    _, tau = _fine(obs, fn, {})
    mid = tau[1:-1]
    return {"mean": float(np.mean(mid)), "tail": float(np.mean(mid < 0.1))}


def check_risk_averse(a, obs, ctx) -> str:
    limit = a.meta["risk_averse"]["max_mean"]
    out = []
    for fn in a.meta["functions"]:
        m = measures(obs, fn)["mean"]
        if not m <= limit:
            raise Fail(f"{fn}: not risk-averse by the margin asked: E_u[β(u)] = {m:.4f}, it must be ≤ {limit:g}, "
                       f"i.e. at least {0.5 - limit:g} below the mean's 0.5 (β(u) = u): put more weight on low "
                       f"quantile levels")
        out.append(f"{fn}: E_u[β(u)] = {m:.4f} ≤ {limit:g} (the mean's 0.5 minus the margin {0.5 - limit:g})")
    return "; ".join(out)


def parameter_reason(obs, fn: str) -> str:
    """The design's parameter check for ``fn`` (raises Fail), see the module docstring."""
    params = [k for k, d in obs.params(fn).items() if d is not None]
    if not params:
        raise Fail(f"{fn} has no keyword parameter with a numeric default: give your measure one, e.g. "
                   f"def {fn}(u, alpha=0.1)")
    tried, best, refused = obs.plan.of(fn, ("tried",)), None, []
    for s in tried:
        if faults(obs, [s]):
            refused.append(s)                  # outside the parameter's range (the contract breaks there)
            continue
        share = obs.share_changed(fn, s.kwargs) or 0.0
        if best is None or share > best[1] and best[1] < MIN_SHARE:    # the first value that is enough, in order
            best = (s, share)
    names = ", ".join(params)
    if best is None:
        raise Fail(f"{fn}: no value of {names} other than the default meets the contract (tried "
                   f"{', '.join(label(fn, s.kwargs)[len(fn) + 4:-1] for s in refused[:5])}): give the parameter a "
                   f"range around its default")
    s, share = best
    (k, v), = s.kwargs.items()
    n = len(obs.plan.inputs["points64"])
    if share >= MIN_SHARE:
        return f"{fn}: {k}={v:.4g} changes τ by more than {MIN_CHANGE:g} on {100 * share:.0f}% of u " \
               f"(at least {100 * MIN_SHARE:.0f}% asked)"
    raise Fail(f"{fn}: {names} ignored, or acting on too little of u: the largest change, at {k}={v:.4g}, moves τ by "
               f"more than {MIN_CHANGE:g} at {round(share * n)} of {n} u ({100 * share:.1f}%; the check asks for "
               f"{100 * MIN_SHARE:.0f}%): a parameter should reshape β over a range of u, not at a point")


def check_behaviour(a, obs, ctx) -> str:
    if ctx.get("fast"):
        return f"SKIP: not run (--fast): O-RAAC trained on the risky bandit, seeds {', '.join(map(str, SEEDS))}"
    if not ctx.get("contract_ok"):
        return "SKIP: not run: the contract check failed (training refuses such a β)"
    if "reference" in ctx.get("failed", ()):       # the formula is wrong: no training says more (and it is slow)
        return ("SKIP: not run: the formula failed the reference check; fix it first, the bandit then checks what "
                "it makes the agent do")
    spec = a.meta["behaviour"]
    fn, kwargs, expect = spec["function"], spec["kwargs"], spec["expect"]
    u, tau = _fine(obs, fn, kwargs)
    beta = bandit.from_values(u, tau, label(fn, kwargs))
    t0, outs = time.time(), []
    for seed in SEEDS:
        outs.append((seed, bandit.run(beta, seed=seed)))
        if outs[-1][1]["choice"] != expect:
            break
    what = (f"O-RAAC with {label(fn, kwargs)} (its τ on {len(u)} u, interpolated) on the risky bandit chose "
            + ", ".join(f"{o['choice']} on seed {s} (a = {o['action']:+.2f})" for s, o in outs))
    if len(outs) == len(SEEDS) and all(o["choice"] == expect for _, o in outs):
        return f"{what}: {expect} on every seed, in {time.time() - t0:.0f} s"
    w = bandit.tail_weight(beta)
    hint = (f"β gives weight {w:.2f} to the worst 10% of outcomes (τ < 0.1); the {expect} action needs "
            f"{'more' if expect == 'safe' else 'less'} than {bandit.TAIL_WEIGHT_NEEDED:.2f}, and training finds "
            f"it reliably only well above (docs/coursework.md)")
    if float(np.mean(tau)) > 0.5:
        hint += "; β looks at the upper tail (the best outcomes) instead of the lower one"
    raise Fail(f"{what}; expected {expect} on seeds {', '.join(map(str, SEEDS))}: {hint}")


# ---------------------------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------------------------
NUMBER = r"(-?\d*\.\d+|-?\d+)(?!\w|\.\w)"          # a number, not the "0." of "0.xxx"


def _sections(text: str) -> dict[str, str]:
    parts, name = {}, None
    for line in text.splitlines():
        m = re.match(r"#{2,}\s*(.+?)\s*$", line)
        if m:
            name = m.group(1)
            parts[name] = ""
        elif name is not None:
            parts[name] += line + "\n"
    return parts


def _own_words(section: str, template: str) -> int:
    """Words of ``section`` that are not on a line of the template's section."""
    prompt = {line.strip() for line in template.splitlines() if line.strip()}
    return len(re.findall(r"\w+", "\n".join(line for line in section.splitlines() if line.strip() not in prompt)))


def _table_rows(section: str) -> dict[str, list[float] | None]:
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.strip().startswith("|") and cells and cells[0] in TABLE_ROWS:
            try:
                rows[cells[0]] = [float(c.replace("−", "-")) for c in cells[1:] if c]
            except ValueError:
                rows[cells[0]] = None
    return rows


def check_report(a, obs, ctx) -> str:
    path = ctx["path"]
    report = path.parent / a.meta["report"]
    if not report.is_file():
        raise Fail(f"{report} not found: write your report there (python -m tinyoraac.coursework start "
                   f"{a.name} copies the template)")
    text = report.read_text(encoding="utf-8", errors="replace")
    if PLACEHOLDER in text:
        raise Fail(f"report not written: {report.name} still contains '{PLACEHOLDER}'")
    have, template = _sections(text), _sections((a.folder / a.meta["report"]).read_text(encoding="utf-8"))
    missing = [s for s in SECTIONS if s not in have]
    if missing:
        raise Fail(f"{report.name} has no section {', '.join(f'## {s}' for s in missing)} "
                   f"(keep the template's headings)")
    for s in ("Definition", "What it does"):
        n = _own_words(have[s], template.get(s, ""))
        if n < MIN_WORDS:
            raise Fail(f"{report.name}: section '{s}' has {n} words of your own, write at least {MIN_WORDS}")
    fn = next(iter(a.meta["functions"]))
    m = measures(obs, fn)
    for what, key, pattern in (("E_u[β(u)]", "mean", r"E_u\[β\(u\)\]\s*=\s*"),
                               ("P_u(β(u) < 0.1)", "tail", r"P_u\(β\(u\)\s*<\s*0\.1\)\s*=\s*")):
        found = re.search(pattern + NUMBER, have["Definition"])
        if not found:
            raise Fail(f"{report.name}: the Definition does not state '{what} = <number>' (at your defaults)")
        if abs(float(found.group(1)) - m[key]) > REPORT_TOL:
            raise Fail(f"{report.name}: it states {what} = {found.group(1)}, the grader measures {m[key]:.3f} at "
                       f"your defaults (within {REPORT_TOL:g} asked)")
    rows = _table_rows(have["On the car"])
    for row in TABLE_ROWS:
        r = rows.get(row)
        if r is None or len(r) != 4 or not (0 <= r[2] <= r[3] <= 401):
            raise Fail(f"{report.name}: the car table's row '{row}' needs four numbers: mean, CVaR_0.1, risky steps, "
                       f"total steps (0 ≤ risky ≤ total ≤ 401)")
    words = len(re.findall(r"\w+", text))
    return (f"TEACHER: {report.name}: {words} words, its sections written, E_u[β(u)] and P_u(β(u) < 0.1) as "
            f"measured, the car table filled; whether it explains what the measure does is for the teacher to read")
