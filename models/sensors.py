"""Sensors and the driver: the flex sensor of Fig. 6 (Eq 34), the R3 measurement of the
self-sensing (section 4) and the PWM voltage driver, each with the imperfections of the rig.

Every noise is seeded (models/functions.gauss_noise): the same numbers in the FMU and in
the reference simulator, for any step size. The noise streams are kept apart by the sign of
the sample index (white noise k >= 0, slow drift k < 0) and by each sensor's own seed.
"""

from __future__ import annotations

import sympy as sp

from .block import Block, Param, Port, State
from .functions import gauss_noise, maximum, minimum
from .sma import clip

SEED = {"min": 0.0, "max": 4294967295.0}     # a noise seed is a 32-bit unsigned integer


# The sample index is floor(t rate + NOISE_EPS): a communication point on a sample boundary
# (t = k dt with dt rate an integer, the default 1 kHz on a 50 ms grid) draws the sample that
# starts there whatever the last bit of t (k dt rounds to either side of n/rate: floor(t rate)
# alone changed its sample at 97 of 20000 points of a 10 ms grid). It moves each boundary a
# millionth of a sample earlier; the rounding of t rate stays far below that up to t rate ~ 1e9.
NOISE_EPS = 1e-6


def white_noise(seed, rate, t):
    """Seeded standard-normal white noise held over 1/rate."""
    return gauss_noise(seed, sp.floor(t * rate + NOISE_EPS))


def slow_drift(seed, time_constant, t):
    """Seeded standard-normal noise linearly interpolated between samples time_constant apart:
    continuous, with a correlation time of about time_constant."""
    s = t / time_constant
    k = sp.floor(s)
    return (1 - (s - k)) * gauss_noise(seed, -1 - k) + (s - k) * gauss_noise(seed, -2 - k)


def quantised(v, lsb):
    """v rounded to the nearest multiple of lsb."""
    return lsb * sp.floor(v / lsb + sp.Rational(1, 2))


class FlexSensor(Block):
    """The flex-sensor voltage for a tip position: the forward of Eq 34 (docs/reading.md).

    Eq 34 reads the position back as x = x_s atan(N1 V_nor)/N2 with
    V_nor = (V_sensor - V_min)/(V_max - V_min); V_min = 2.66 V at x = 0 and V_max = 2.32 V
    at the largest bend (the subscripts name the position extremes). So

        V_sensor = ADC(V_min + (V_max - V_min) tan(N2 x_f / x_s)/N1 + n_white + n_drift)

    x_f is x through a first-order lag tau (the sensor and its mounting); n_white is seeded
    Gaussian white noise of standard deviation noise_std held over 1/noise_rate, n_drift a
    seeded slow Gaussian drift of standard deviation drift_std and correlation time
    drift_time; the ADC rounds to adc_bits bits over adc_ref volts (0 bits: no quantisation).
    """

    params = {
        "V_min": Param(2.66, "V", "sensor voltage at x = 0 (Table 3 'V_min')", min=0.0, max=5.0),
        "V_max": Param(2.32, "V", "sensor voltage at the largest bend (Table 3 'V_max')", min=0.0, max=5.0),
        "N1": Param(9.5, "1", "Eq 34 coefficient N1 (Table 3)", min=1e-3, max=1e3),
        "N2": Param(1.55, "1", "Eq 34 coefficient N2 (Table 3)", min=1e-3, max=1e3),
        "x_s": Param(74.0, "mm", "Eq 34 position scale: 70 mm at V_nor = 1", min=1.0, max=1e3),
        "tau": Param(0.5, "s", "time constant of the sensor lag", min=1e-3, max=100.0),
        "noise_std": Param(0.5e-3, "V", "standard deviation of the white voltage noise", min=0.0, max=1.0,
                           tunable=True),
        "noise_rate": Param(1000.0, "Hz", "rate at which a new white-noise sample is drawn", min=1e-3, max=1e6),
        "drift_std": Param(0.0, "V", "standard deviation of the slow voltage drift", min=0.0, max=1.0,
                           tunable=True),
        "drift_time": Param(60.0, "s", "correlation time of the drift", min=1e-3, max=1e6),
        "seed": Param(1.0, "1", "noise seed (an integer)", **SEED),
        "adc_bits": Param(12.0, "1", "ADC resolution in bits (0: no quantisation)", min=0.0, max=24.0),
        "adc_ref": Param(5.0, "V", "ADC reference voltage", min=1e-3, max=100.0),
    }
    inputs = {"x": Port("mm", "tip position")}
    outputs = {"V": Port("V", "flex-sensor voltage V_sensor")}
    states = {"x_f": State(0.0, "mm", "tip position seen through the sensor lag")}

    def deriv(self, t, x, u, p):
        return {"x_f": (u.x - x.x_f) / p.tau}

    def output(self, t, x, u, p):
        v_nor = sp.tan(minimum(p.N2 * x.x_f / p.x_s, 1.5)) / p.N1
        v = (p.V_min + (p.V_max - p.V_min) * v_nor + p.noise_std * white_noise(p.seed, p.noise_rate, t)
             + p.drift_std * slow_drift(p.seed, p.drift_time, t))
        return {"V": sp.Piecewise((v, p.adc_bits < 0.5), (quantised(v, p.adc_ref / 2**p.adc_bits), True))}


class ResistanceMeter(Block):
    """R3 as the self-sensing measures it (section 4, Eq 35): the resistance with seeded white
    noise of standard deviation noise_std, held over 1/noise_rate."""

    params = {
        "noise_std": Param(4e-3, "Ohm", "standard deviation of the R3 measurement noise", min=0.0, max=1.0,
                           tunable=True),
        "noise_rate": Param(1000.0, "Hz", "rate at which a new noise sample is drawn", min=1e-3, max=1e6),
        "seed": Param(2.0, "1", "noise seed (an integer)", **SEED),
    }
    inputs = {"R": Port("Ohm", "resistance R3 of the SMA-3 string")}
    outputs = {"R_meas": Port("Ohm", "measured R3")}

    def output(self, t, x, u, p):
        return {"R_meas": u.R + p.noise_std * white_noise(p.seed, p.noise_rate, t)}


PWM_FULL_SCALE = 255       # the driver's largest PWM count: V = V_supply at 255


class PwmDriver(Block):
    """The SMA-2 voltage driver with saturation and the resolution of its PWM.

    mode 0: the input V_cmd is a voltage command, saturated to [0, V_max];
    mode 1: the input pwm is a PWM count, saturated to [0, 255]: V = V_supply pwm/255
    (the paper's 8-bit interface, Eq 33).
    The microcontroller sets whole counts: in both modes the voltage is rounded to a multiple
    of V_supply/pwm_levels (pwm_levels = 0: an ideal driver, no rounding).

    V is the mean voltage across the wire, the paper's V_SMA-2 (Eqs 14, 33). What heats the
    wire is its mean square, V2 (docs/model.md, "SMA-2: calibrated to Eq 14"): a switched PWM stage
    (switched = 1, a transistor between the supply and the wire, the way a microcontroller
    drives an SMA wire) applies V_supply for the duty cycle D = V/V_supply, so the mean power
    is D V_supply^2/R = V V_supply/R, linear in V; a linear (DC) stage (switched = 0) gives V^2/R.
    """

    params = {
        "mode": Param(0.0, "1", "0: voltage command, 1: PWM counts", min=0.0, max=1.0),
        "V_max": Param(6.0, "V", "largest voltage the driver delivers", min=0.0, max=100.0),
        "V_supply": Param(6.0, "V", "voltage at PWM 255", min=1e-3, max=100.0),
        "pwm_levels": Param(255.0, "1", "PWM steps from 0 to V_supply (0: ideal, unquantised driver)",
                            min=0.0, max=65535.0),
        "switched": Param(1.0, "1", "1: switched PWM stage (mean power V V_supply/R); 0: linear stage (V^2/R)",
                          min=0.0, max=1.0),
    }
    inputs = {"V_cmd": Port("V", "SMA-2 voltage command (saturated to [0, V_max])", min=-100.0, max=100.0),
              "pwm": Port("1", "SMA-2 PWM count (saturated to [0, 255])", min=-1e4, max=1e4)}
    outputs = {"V": Port("V", "mean voltage across the SMA-2 wire"),
               "V2": Port("V2", "mean square voltage across the SMA-2 wire (what heats it)")}

    def output(self, t, x, u, p):
        v = sp.Piecewise((p.V_supply * clip(u.pwm, 0, PWM_FULL_SCALE) / PWM_FULL_SCALE, p.mode > 0.5), (clip(u.V_cmd, 0, p.V_max), True))
        lsb = p.V_supply / maximum(p.pwm_levels, 1)          # (unused with pwm_levels = 0)
        v = sp.Piecewise((v, p.pwm_levels < 0.5), (minimum(quantised(v, lsb), p.V_max), True))
        return {"V": v, "V2": p.switched * v * p.V_supply + (1 - p.switched) * v**2}
