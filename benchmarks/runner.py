"""``python -m benchmarks.runner``: the grid runner's command (:mod:`benchmarks.cli`), under the name every
recorded run's command line uses. The runner's parts: :mod:`benchmarks.grid_spec` (grid specification),
:mod:`benchmarks.storage` (atomic files, digests, checkpoints, locks), :mod:`benchmarks.envs` (hyperparameters
and envs), :mod:`benchmarks.provenance` (versions, git, CPU), :mod:`benchmarks.training` (one run: callback,
checkpoints, resume), :mod:`benchmarks.backends` (local pool, Ray), :mod:`benchmarks.cli` (the command line).
"""

import sys

from benchmarks.cli import main

if __name__ == "__main__":
    sys.exit(main())
