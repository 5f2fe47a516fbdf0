"""Training sweeps (``python -m toolkit.sweep``): sweep files and the shipped ones (``smoke.yaml``,
``paper.yaml``), running one trial, the Ray and local backends, the progress table and summary."""
