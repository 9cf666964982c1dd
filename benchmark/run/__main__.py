"""``python -m spbench.run TASK_FD RESULT_FD``: the model process (:func:`spbench.run.child.main`)."""

import sys

from spbench.run.child import main

if __name__ == "__main__":  # (imported, e.g. by a walk over the package's modules: nothing happens)
    sys.exit(main())
