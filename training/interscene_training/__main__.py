"""``python -m interscene_training train|eval|bench|export|curves|sample-seated|export-postures|seated-report|tuck-seated|merge-seated|snapshot`` (see train.py)."""

from .train import main

main()
