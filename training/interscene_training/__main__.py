"""``python -m interscene_training train|eval|bench|export`` (see train.py)."""

from .train import main

main()
