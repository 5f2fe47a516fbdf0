"""The paper's qualitative claims, each with a verdict computed from our numbers only (``claims``).

Time to goal counts successful episodes only; two methods are compared on the episodes both solved where both
reports carry ``per_episode`` outcomes of the same episodes, otherwise on each method's mean over its own
successes. "Comparable" means at most ``1 + COMPARABLE`` times the peer's time; "converged" means a success
rate of at least ``TARGET_SUCCESS`` (90 %, the project's target). A time comparison that rests on fewer than
``MIN_SUCCESSES`` (30) successful episodes of a method (or episodes both solved) is *inconclusive*; a claim is
"does not hold" when a conclusive comparison refutes it, "holds" when every comparison is conclusive and
supports it, and "inconclusive" otherwise (in each configuration, then over all of them). The claims compare
the paper's methods: reference rows (the oracle, variants of a baseline) and ablations (``role`` in
``toolkit/methods.py``), like methods outside that table, are never a claim's peers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from evaluate.figures.runs import EXPERIMENT_RECORDS, load_run, seeds_of_recipe
from evaluate.figures.training_time import convergence
from evaluate.results.formatting import name, ordered, pct
from evaluate.results.loading import (ConfigResults, Measurement, Results, mean_time_over, ordered_configs,
                                      solved_by_all)
from toolkit.methods import ConfigKey, paper_methods

TARGET_SUCCESS = 0.90
MIN_SUCCESSES = 30  # fewer successful episodes behind a time comparison: inconclusive
COMPARABLE = 0.10
PAPER_METHODS = frozenset(paper_methods())  # the peers of the time claims: no reference or ablation rows
GROWTH = 1.5  # "almost exponential" training time: every extra robot multiplies it by at least this
# Paper numbers (seeds/000_861c9ca7959c6fb9.txt, Sec. IV "Experimental Results").
PAPER_COLLISIONS = {"marl": {3: 84, 4: 192, 5: 354}, "marl-rvo": {3: 0, 4: 0, 5: 0}}  # Table I (table:cap1)
PAPER_OBSTACLES = 3
PAPER_RUNS = 500
CITE_TABLE = "Sec. IV-B, Table I (table:cap1)"
CITE_TIME = "Sec. IV-B and Fig. fig:timeplots"
CITE_SETUP = "Sec. IV-A (Experimental Setup Details)"


@dataclass
class Claim:
    key: str
    text: str
    citation: str
    verdict: str  # "holds" | "does not hold" | "inconclusive" | "not measured"
    evidence: list[str]


def _verdict(outcome: bool | str) -> str:
    return outcome if isinstance(outcome, str) else ("holds" if outcome else "does not hold")


def _overall(outcomes: list[bool | str]) -> str:
    """The claim's verdict from its per-configuration outcomes (True, False or "inconclusive")."""
    verdicts = [_verdict(o) for o in outcomes]
    if not verdicts:
        return "not measured"
    if "does not hold" in verdicts:
        return "does not hold"
    return "holds" if all(v == "holds" for v in verdicts) else "inconclusive"


def _minutes_to_target(record_dir: Path) -> float | str:
    """Training minutes (warm starts: with their parents') until the run in ``record_dir`` first reached a
    ``TARGET_SUCCESS`` validation success rate, or why that is not known."""
    if not (record_dir / "evaluations.csv").is_file():
        return f"no training record {record_dir.name} with an evaluations.csv"
    try:
        reached = convergence(load_run(record_dir), target=TARGET_SUCCESS)
    except ValueError as error:
        return str(error)
    if reached.convergence_minutes is None:  # not converged
        return f"its run never reached {pct(TARGET_SUCCESS)} in validation"
    return reached.convergence_minutes


def _comparisons_verdict(supports: list[bool], conclusive: list[bool]) -> bool | str:
    """One configuration's outcome from its peer comparisons (does each support the claim, does each rest on
    at least ``MIN_SUCCESSES`` episodes): a conclusive refutation wins, "holds" needs every comparison conclusive
    and supporting, anything else is inconclusive."""
    if any(c and not s for s, c in zip(supports, conclusive)):
        return False
    return True if all(conclusive) and all(supports) else "inconclusive"


def _basis(a: Measurement, b: Measurement) -> int:
    """Successful episodes a comparison of ``a`` and ``b`` rests on: those both solved (same episodes listed),
    else the smaller of the two success counts."""
    both = solved_by_all([a, b])
    return len(both) if both else min(a.successes, b.successes)


def _versus(a: Measurement, b: Measurement) -> tuple[float, float, str]:
    """The times (s) of ``a`` and ``b`` that decide a comparison, and ``b``'s description.

    Where both reports list per-episode outcomes of the same episodes, the means over the episodes both solved
    (a method that solves only the easy episodes gets no credit for it); otherwise each method's mean over its
    own successful episodes (the paper's metric).
    """
    described = f"{name(b.method)} {b.ttg:.2f} s ({b.successes}/{b.record['episodes']} successful"
    both = solved_by_all([a, b])
    if both is None:
        return a.ttg, b.ttg, described + ")"
    if not both:
        return a.ttg, b.ttg, described + "; no episode solved by both: own means compared)"
    ta, tb = mean_time_over(a, both), mean_time_over(b, both)
    return ta, tb, described + f"; on the {len(both)} episodes both solved: {ta:.2f} s vs {tb:.2f} s)"


def _ttg(m: Measurement) -> str:
    return f"{name(m.method)} {m.ttg:.2f} s ({m.successes}/{m.record['episodes']} successful)"


def claims(results: Results) -> list[Claim]:
    """The paper's qualitative claims, each with a verdict computed from our numbers."""
    out = []
    keys = ordered_configs(results)

    def timed(entry: ConfigResults, method: str) -> Measurement | None:
        m = entry.methods.get(method)
        return m if m is not None and m.ttg is not None else None

    def faster(method: str, peer_names: Iterable[str] | None, factor: float) -> tuple[list[bool], list[str]]:
        """``method``'s time below ``factor`` × each peer's (``<=`` when ``factor > 1``) in every configuration."""
        outcomes, evidence = [], []
        for key in keys:
            entry = results.configs[key]
            ours = timed(entry, method)
            names = [n for n in ordered(entry.methods) if n != method] if peer_names is None else peer_names
            peers = [m for n in names if n in PAPER_METHODS and (m := timed(entry, n)) is not None]
            if ours is None or not peers:
                continue
            versus = [_versus(ours, p) for p in peers]
            supports = [ta <= factor * tb if factor > 1 else ta < tb for ta, tb, _ in versus]
            bases = [_basis(ours, p) for p in peers]
            thin = [f"{name(p.method)} {n}" for p, n in zip(peers, bases) if n < MIN_SUCCESSES]
            refuting = [name(p.method) for p, n, s in zip(peers, bases, supports) if n >= MIN_SUCCESSES and not s]
            ok = _comparisons_verdict(supports, [n >= MIN_SUCCESSES for n in bases])
            outcomes.append(ok)
            evidence.append(f"{key.name}: {_ttg(ours)} vs " + ", ".join(d for _, _, d in versus)
                            + (f" (comparable: at most {factor:.2f} × the peer's time)" if factor > 1 else "")
                            + (f" (fewer than {MIN_SUCCESSES} successful episodes behind the comparison with "
                               + ", ".join(thin) + ")" if thin else "")
                            + (f" (refuted by the conclusive comparison with {', '.join(refuting)})"
                               if refuting and thin else "")
                            + f" → {_verdict(ok)}")
        return outcomes, evidence

    # 1-3. Time to goal.
    o, e = faster("marl", None, 1.0)
    out.append(Claim("marl_fastest", "MARL gives the best (lowest) time to goal, over its collision-free runs",
                     CITE_TIME, _overall(o), e))
    o, e = faster("marl-rvo", ("rvo", "gap"), 1 + COMPARABLE)
    out.append(Claim("marl_rvo_vs_planners", f"MARL+RVO is faster than or comparable to (within "
                     f"{100 * COMPARABLE:.0f}%) GAP and RVO in time to goal", CITE_TIME, _overall(o), e))
    o, e = faster("marl", ("marl-rvo",), 1.0)
    out.append(Claim("marl_faster_than_marl_rvo", "Vanilla MARL is faster than MARL+RVO (the safety layer costs "
                     "time)", "Sec. IV-B", _overall(o), e))

    def collisions(method_set: tuple[str, ...], want_zero: bool) -> tuple[list[bool], list[str]]:
        outcomes, evidence = [], []
        for key in keys:
            entry = results.configs[key]
            for method in method_set:
                m = entry.methods.get(method)
                if m is None:
                    continue
                ok = (m.record["collisions"] == 0) == want_zero
                outcomes.append(ok)
                evidence.append(f"{key.name}: {name(method)} {m.record['collisions']} collisions in "
                                f"{m.record['collision_episodes']} of {m.record['episodes']} episodes → "
                                f"{'holds' if ok else 'does not hold'}")
        return outcomes, evidence

    # 4-6. Collisions.
    o, e = collisions(("marl-rvo",), True)
    out.append(Claim("marl_rvo_safe", "MARL+RVO has no collision (Table I: 0 / 0 / 0)", CITE_TABLE, _overall(o), e))
    o, e = collisions(("rvo", "gap"), True)
    out.append(Claim("planners_safe", "RVO and GAP produce collision-free trajectories", "Sec. IV-B", _overall(o), e))
    o, e = collisions(("marl",), False)
    out.append(Claim("marl_unsafe", "Vanilla MARL is not collision-free (Table I: 84 / 192 / 354 collisions)",
                     CITE_TABLE, _overall(o), e))

    # 7-8. Convergence (success rate against the target).
    def success(method: str, below: bool) -> tuple[list[bool], list[str]]:
        outcomes, evidence = [], []
        for key in keys:
            m = results.configs[key].methods.get(method)
            if m is None:
                continue
            ok = (m.record["success_rate"] < TARGET_SUCCESS) == below
            outcomes.append(ok)
            evidence.append(f"{key.name}: {name(method)} success {pct(m.record['success_rate'])} of "
                            f"{m.record['episodes']} episodes (target {pct(TARGET_SUCCESS)}) → "
                            f"{'holds' if ok else 'does not hold'}")
        return outcomes, evidence

    o, e = success("cppo", True)
    out.append(Claim("cppo_fails", f"C-PPO does not converge to an acceptable coverage policy (success below "
                     f"{pct(TARGET_SUCCESS)})", "Sec. IV-B", _overall(o), e))
    o, e = success("marl-rvo", False)
    out.append(Claim("marl_rvo_converges", f"MARL+RVO converges (success at least {pct(TARGET_SUCCESS)}) as robots "
                     "and obstacles are added and with non-holonomic dynamics", "Sec. IV-B, Figs. "
                     "fig:trainingcurveholonomic and fig:trainingcurvenonholo", _overall(o), e))

    # 9. Training time against the number of robots: the time to a 90% validation success rate of each converged
    # MARL+RVO checkpoint's run, read from its committed record (what the training_time figure draws), averaged
    # with the other seeds of its recipe on record (results/training and results/experiments).
    groups: dict[tuple[int, str], list[tuple[int, float]]] = {}
    outcomes, evidence, per_seed = [], [], []
    folders = [results.results_dir / "training", results.results_dir / EXPERIMENT_RECORDS]
    for record in results.checkpoints:
        try:
            key = ConfigKey.parse(record["config"])
        except ValueError:
            continue
        if record["method"] != "marl-rvo" or (record.get("test_success_rate") or 0.0) < TARGET_SUCCESS:
            continue
        shipped = results.results_dir / "training" / key.run_name("marl-rvo", record["seed"])
        minutes = _minutes_to_target(shipped)
        if isinstance(minutes, str):
            evidence.append(f"{key.name}: left out ({minutes})")
            continue
        seeds = [(load_run(path).seed, _minutes_to_target(path)) for path in seeds_of_recipe(shipped, folders)]
        reached = [m for _, m in seeds if not isinstance(m, str)]
        groups.setdefault((key.obstacles, key.dynamics), []).append((key.robots, sum(reached) / len(reached)))
        per_seed.append(f"{key.name}: mean over the {len(reached)} of {len(seeds)} seed(s) of the shipped recipe "
                        "that reached it: " + ", ".join(f"seed {s} " + (f"{m:.1f} min" if not isinstance(m, str)
                                                                       else f"left out ({m})") for s, m in seeds))
    for (obstacles, dynamics), points in sorted(groups.items()):
        points.sort()
        if len(points) < 3:
            continue
        ratios = [b[1] / a[1] for a, b in zip(points, points[1:])]
        ok = all(r >= GROWTH for r in ratios)
        outcomes.append(ok)
        evidence.append(f"K{obstacles}_{dynamics}: minutes to a {pct(TARGET_SUCCESS)} validation success rate "
                        "(mean over seeds) " + ", ".join(f"N={n} {t:.1f}" for n, t in points)
                        + "; ratios " + ", ".join(f"{r:.2f}" for r in ratios) + f" (need ≥ {GROWTH}) → "
                        + ("holds" if ok else "does not hold"))
    if not outcomes:
        evidence.append(f"needs converged MARL+RVO checkpoints (test success ≥ {pct(TARGET_SUCCESS)}) whose run "
                        "records (results/training/marl-rvo_<config>_s<seed>) reached it in validation, for at "
                        "least 3 robot counts with the same obstacles and dynamics")
    evidence.extend(per_seed)
    out.append(Claim("training_time_growth", f"Training time grows almost exponentially with the number of robots "
                     f"(each extra robot multiplies the time to a {pct(TARGET_SUCCESS)} validation success rate by "
                     f"at least {GROWTH})", "Sec. V-A (Caveats), Fig. "
                     "fig:convergencetime", _overall(outcomes), evidence))
    return out
