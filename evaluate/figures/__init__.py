"""Figure commands: each ``python -m evaluate.figures.<name> --out DIR`` writes PNG files into DIR."""
