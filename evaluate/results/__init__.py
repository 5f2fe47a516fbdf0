"""``python -m evaluate.results``: ``docs/RESULTS.md`` from the committed result files, in one command.

    python -m evaluate.results [--results DIR] [--figures-dir DIR] [--checkpoints DIR] [--notes FILE]
        [--out FILE] [--run [--force] [--episodes E] [--workers W] [--configs N3_K3_holonomic,...]]
        [--figures] [--date YYYY-MM-DD]

Inputs (all optional; what is absent is reported as missing, with the command that produces it):

- ``RESULTS/compare/N{N}_K{K}_{dynamics}.json``: one ``python -m evaluate.compare`` report per configuration,
  all methods, 500 episodes of the evaluation stream (seed 10000 + i), written by::

      python -m evaluate.compare --robots N --obstacles K --dynamics D --episodes 500 --workers 2 \\
          --json RESULTS/compare/N{N}_K{K}_{D}.json

  or, for every configuration of ``RUN_CONFIGS`` at once, by ``python -m evaluate.results --run`` (which
  calls ``evaluate.compare.compare`` and adds a ``provenance`` block: the equivalent command, the machine and
  the SHA-256 of each learned method's ``model.pt``, so that a re-shipped checkpoint marks the file stale).
- ``RESULTS/baselines/*.json``: older compare reports (RVO and GAP for N = 3..5, K = 2..4, holonomic). A
  method measured in ``compare/`` takes precedence; a baseline file only fills in methods it lacks.
- ``RESULTS/bench.json``: ``python -m evaluate.bench --peers`` (speed ratios against the peers).
- ``CHECKPOINTS/<method>/<config>/meta.json`` (+ ``TRAINING.md`` and the run's ``results.json``, as
  ``python -m toolkit.ship`` writes them):
  the training record of every shipped checkpoint, and the hashes that decide staleness. ``--run`` always
  evaluates the repository's own ``checkpoints/`` (that is where ``evaluate.compare`` loads them from).
- ``FIGURES/*.png``: embedded with links relative to the output file. ``--figures`` first calls ``main(argv)``
  of every figure module in ``evaluate/figures/`` with the arguments the module itself declares
  (``document_argv(RESULTS)``, see ``evaluate/results/figures.py``) plus ``--out FIGURES``; a figure whose
  inputs are missing is skipped with a note on the terminal.
- ``RESULTS/training/<run>/{config.yaml,evaluations.csv,results.json}``: the records of the training runs
  behind the checkpoints and the extra seeds (copied from ``runs/``, which is not committed); the training
  curves and the training-time figure read them.
- ``docs/results_notes.md`` (``--notes``): hand-written notes, included verbatim in "Differences from the paper".

Verdicts on the paper's claims are computed from the numbers only (``claims``). Time to goal counts successful
episodes only (success requires no collision: the paper's "collision-free runs only"); two methods are compared
on the episodes both solved where both reports carry ``per_episode`` outcomes of the same episodes, otherwise
on each method's mean over its own successes. "Comparable" means at most ``1 + COMPARABLE`` (1.1) times the
peer's time; "converged" means a success rate of at least ``TARGET_SUCCESS`` (90 %, the project's target).

The output is deterministic: the only date is the "generated on" line (``--date`` fixes it); the machine
section describes the machine that renders and the CPU behind every result file. A malformed input raises
``ResultsError`` naming the file.

Modules: ``loading`` (files, checks, staleness, the commands that produce them), ``claims`` (verdicts),
``formatting`` and ``rendering`` (the document, one function per section), ``reference`` (the reference, safety
and deviation files and their sections), ``time_target`` (MARL+RVO's time to goal against the target and the
fixed-labeling floor), ``figures`` (the figure commands), ``orchestration`` (``--run``, ``--figures``, the CLI).
"""

from evaluate.results.claims import (COMPARABLE, GROWTH, PAPER_COLLISIONS, PAPER_OBSTACLES, PAPER_RUNS,
                                     TARGET_SUCCESS, Claim, claims)
from evaluate.results.figures import draw_figures, figure_argv, figure_commands, figure_modules
from evaluate.results.loading import (EPISODES, MADDPG_BENCH, RUN_CONFIGS, TIME_KEYS, WORKERS, ConfigResults,
                                      Measurement, Results, ResultsError, compare_command, load_checkpoints,
                                      load_report, load_results, stale_reason)
from evaluate.results.orchestration import main, parse_args, run_comparisons
from evaluate.results.rendering import render, section_bench

__all__ = ["COMPARABLE", "EPISODES", "GROWTH", "MADDPG_BENCH", "PAPER_COLLISIONS", "PAPER_OBSTACLES", "PAPER_RUNS",
           "RUN_CONFIGS", "TARGET_SUCCESS", "TIME_KEYS", "WORKERS", "Claim", "ConfigResults", "Measurement", "Results",
           "ResultsError", "claims", "compare_command", "draw_figures", "figure_argv", "figure_commands",
           "figure_modules", "load_checkpoints", "load_report", "load_results", "main", "parse_args", "render",
           "run_comparisons", "section_bench", "stale_reason"]
