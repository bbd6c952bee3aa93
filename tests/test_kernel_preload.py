"""The env's constructor loads every Warp module its resets and steps launch (uav_warp.kernel_preload).

Run in a fresh interpreter: in the test process earlier tests have loaded the modules already. A module is loaded
per device and block size (its ``execs``); after construction, resets and steps with wind, drawn airframes,
latency and sensor faults on must load none.
"""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SCRIPT = r"""
import json, torch, warp as wp
wp.config.quiet = True
from warp._src import context as C
from tasks import make_env

def loaded():
    return sorted(f"{name}@{key[1]}" for name, m in C.user_modules.items() for key in getattr(m, "execs", {}))

env = make_env("robust_dr_wind_0-8_latency_0-80ms", num_envs=8, device="cpu", seed=0, privileged_critic=True)
built = loaded()
env.reset()
for _ in range(5):
    env.step(torch.rand(8, 4) * 2 - 1)
print(json.dumps({"built": built, "after": loaded()}))
"""


def test_constructor_loads_every_module_the_step_launches():
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": ROOT})
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    built, after = set(got["built"]), set(got["after"])
    assert after - built == set(), f"loaded only at the first reset or step: {sorted(after - built)}"
    names = {b.split("@")[0] for b in built}
    for expected in ("newton._src.solvers.xpbd.kernels", "tasks.landing_kernels", "uav_warp.sensors",
                     "uav_warp.wind", "uav_warp.dynamics"):
        assert expected in names
    assert any(n.startswith("narrow_phase_") for n in names)  # the generated narrow phase, typed by the warm-up
