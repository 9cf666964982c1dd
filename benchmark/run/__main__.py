"""``python -m spbench.run TASK_FD RESULT_FD``: the model process (:func:`spbench.run.child.main`)."""

import sys

from spbench.run.child import main

sys.exit(main())
