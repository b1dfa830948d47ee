"""What importing flexopt and running a qp step load: numpy, scipy and casadi, and none of the
heavy packages that only some features use (checked in a fresh interpreter)."""
from __future__ import annotations

import json
import subprocess
import sys

#: Packages that a feature other than the step loads when it is used: numba (the explored rule's
#: index), pinocchio (arms), elastica (the rod plant), dask, matplotlib and plotly (figures), the
#: DDS stack and viser (the node and the console).
ON_DEMAND = ("numba", "llvmlite", "pinocchio", "elastica", "dask", "distributed", "matplotlib", "plotly",
             "cyclonedds", "rclpy", "viser")

_CHILD = """
import json, sys
import numpy as np
heavy = {heavy!r}
loaded = lambda: sorted(name for name in heavy if name in sys.modules)
import flexopt
after_import = loaded()
ctrl = flexopt.make_controller("qp", flexopt.load_robot("stiff-flop-3"))
q = ctrl.robot.initial_configuration()
ctrl.reset(q)
result = ctrl.step(q, np.array([0.0, 0.0, 0.01]), 0.01)
print(json.dumps({{"import": after_import, "step": loaded(), "status": result.status,
                   "core": [name in sys.modules for name in ("numpy", "scipy", "casadi")]}}))
"""


def test_import_and_a_qp_step_load_no_feature_package():
    out = subprocess.run([sys.executable, "-c", _CHILD.format(heavy=ON_DEMAND)], capture_output=True, text=True,
                         timeout=300, check=True).stdout
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen["core"] == [True, True, True]
    assert seen["status"] == "optimal"
    assert seen["import"] == [], f"import flexopt loaded {seen['import']}"
    assert seen["step"] == [], f"a qp step loaded {seen['step']}"
