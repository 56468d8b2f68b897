#!/usr/bin/env python3
"""Writes si65-fuel.csv: the fuel flow map of a 1.5 L, 65 kW port-injected gasoline engine.

No public test data comes with a licence to ship, so the map is built from textbook
models, and every coefficient is named here so it can be checked or replaced:

* Willans line (Guzzella & Sciarretta, Vehicle Propulsion Systems, 3rd ed., sec. 3.2):
  fuel power = (brake power + friction power + pumping power) / indicated efficiency.
* Total friction mean effective pressure of 0.8-2 L SI engines (Heywood, Internal
  Combustion Engine Fundamentals, 1988, eq. 13.15): tfmep [bar] = 0.97 + 0.15 N' + 0.05 N'^2,
  N' in 1000 rev/min. It includes the pumping work at wide-open throttle.
* Throttling at part load adds pumping mep, up to ~0.6 bar at closed throttle (Heywood
  fig. 13-11), taken linear in the load.
* Indicated efficiency 0.38 at 3000 rev/min, lower at low speed (heat loss) and high speed.
* Lower heating value of gasoline 43.4 MJ/kg (Guzzella & Sciarretta, table 3.1).

Full-load torque 125 N m from 2500 to 4500 rev/min, 113 N m (65 kW) at 5500 rev/min:
points above it are the Willans line extrapolated (controllers keep the engine below it).
The result has the textbook shape: 255 g/kWh at 2,400 rev/min near full load, 265-305
g/kWh at half load, above 400 g/kWh below a fifth of it, and 0.11 g/s (0.53 L/h) at idle.
"""
import math

V_D = 1.5e-3  # m^3
Q_LHV = 43.4e6  # J/kg

def t_wot(n):
    if n < 2500:
        return 95 + 30 * (n - 800) / 1700
    if n <= 4500:
        return 125.0
    return 125 - 12 * (n - 4500) / 1000

def fuel(n, t):
    """Fuel flow in g/s at n rev/min and brake torque t N m."""
    k = n / 1000
    tfmep = (0.97 + 0.15 * k + 0.05 * k * k) * 1e5
    pmep = 0.6e5 * max(0.0, 1 - t / t_wot(n))
    t_loss = V_D * (tfmep + pmep) / (4 * math.pi)
    eta_i = 0.38 - 0.03 * ((n - 3000) / 3000) ** 2
    w = n * 2 * math.pi / 60
    return (t + t_loss) * w / (eta_i * Q_LHV) * 1e3

if __name__ == "__main__":
    speeds = list(range(800, 6001, 400))
    torques = list(range(0, 141, 10))
    with open("si65-fuel.csv", "w") as f:
        f.write("# Fuel flow map of a 1.5 L, 65 kW gasoline engine; made by si65-fuel.py (see there)\n")
        f.write("speed_rpm,torque_Nm,fuel_g_s\n")
        for n in speeds:
            for t in torques:
                f.write(f"{n},{t},{fuel(n, t):.5f}\n")
    best = min((fuel(n, t) / (t * n * 2 * math.pi / 60) * 3.6e6, n, t)
               for n in speeds for t in torques if t > 0 and t <= t_wot(n))
    print("lowest BSFC %.0f g/kWh at %d rev/min, %d N m; idle %.3f g/s" % (best + (fuel(800, 0),)))
