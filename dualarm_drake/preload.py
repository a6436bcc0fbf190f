"""What a worker helper imports once before forking runs (runner.serve): Drake, the whole
package, and the compiled kernels loaded (kernels.warm_up), so no forked run pays for them."""

import dualarm_drake.run  # noqa: F401
from dualarm_drake import kernels

kernels.warm_up()
