"""Benchmark of the learning stack: environment overhead vs raw mj_step and end-to-end env-steps/s.

Thin entry point so `make bench` covers training too; the figures come from `python -m interscene_training bench`
(see docs/training.md for what each line means).
"""

import sys

from interscene_training.train import main

if __name__ == "__main__":
    main(["bench", *sys.argv[1:]])
