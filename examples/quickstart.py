"""Quick start: track a sinusoid with the discrete-time sliding-mode law eq. (8) on a 1-DOF axis.

Run: python examples/quickstart.py
"""

import math

import numpy as np

from slidingmodes import (
    Axis1D,
    EquivalentControlEstimate,
    JointTask,
    Level,
    OneDofWorld,
    SampledLinear,
    Sensor,
    Sinusoid,
    SlidingModeController,
    Timing,
    TrackingManifold,
    simulate,
)

# plant: m x'' + 2 x' + 10 sin x + 2 sin 3t = f   (the model only knows m)
plant = Axis1D(1.0, damping=2.0, sin_gain=10.0, disturbances=[(2.0, 3.0, 0.0)])
T = 1e-3  # control period [s]

# objective: the manifold sigma = G e + e' = 0, e = x - x_ref
# e' from the backward difference of the measured error (physics notes B.2)
manifold = TrackingManifold(
    JointTask([0], 1), Sinusoid(0.0, 0.5, 2.0), G=20.0, error_rate="difference", name="x"
)
controller = SlidingModeController(
    plant.nominal_model(),
    # D = c / T with c = 0.5: deadbeat (c = 1) is unstable with a differenced velocity
    [Level("x", [manifold], SampledLinear(0.5))],
    estimator=EquivalentControlEstimate(),  # previous-sample equivalent control, eq. (8)
    period=T,
    position_signal="x",
)
sensors = [Sensor("x", quantization=1e-6)]  # a 1 um encoder
traj = simulate(OneDofWorld(plant), controller, sensors, Timing(T, T / 20, duration=5.0))

late = traj["t"] > 1.0
rms = math.sqrt(np.mean(traj["e_x_0"][late] ** 2))
print(f"RMS tracking error after 1 s: {rms * 1e6:.2f} um over {traj.n} samples")
