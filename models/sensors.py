"""Sensors and the driver: the flex sensor of Fig. 6 (Eq 34) and the PWM voltage driver."""

from __future__ import annotations

import sympy as sp

from .block import Block, Param, Port, State
from .functions import gauss_noise, minimum
from .sma import clip


class FlexSensor(Block):
    """The flex-sensor voltage for a tip position: the forward of Eq 34 (READING.md 1.8).

    Eq 34 reads the position back as x = x_s atan(N1 V_nor)/N2 with
    V_nor = (V_sensor - V_min)/(V_max - V_min); V_min = 2.66 V at x = 0 and V_max = 2.32 V
    at the largest bend (the subscripts name the position extremes). So

        V_sensor = V_min + (V_max - V_min) tan(N2 x_f / x_s)/N1 + noise, then ADC-quantised

    x_f is x through a first-order lag tau (the sensor and its mounting); the noise is
    seeded Gaussian white noise of standard deviation noise_std held over 1/noise_rate;
    the ADC has adc_bits bits over adc_ref volts (0 bits: no quantisation).
    """

    params = {
        "V_min": Param(2.66, "V", "sensor voltage at x = 0 (Table 3 'V_min')"),
        "V_max": Param(2.32, "V", "sensor voltage at the largest bend (Table 3 'V_max')"),
        "N1": Param(9.5, "1", "Eq 34 coefficient N1 (Table 3)", min=1e-6),
        "N2": Param(1.55, "1", "Eq 34 coefficient N2 (Table 3)", min=1e-6),
        "x_s": Param(74.0, "mm", "Eq 34 position scale: 70 mm at V_nor = 1", min=1e-3),
        "tau": Param(0.5, "s", "time constant of the sensor lag", min=1e-3),
        "noise_std": Param(0.0, "V", "standard deviation of the voltage noise", min=0.0),
        "noise_rate": Param(1000.0, "Hz", "rate at which a new noise sample is drawn", min=1e-3),
        "seed": Param(1.0, "1", "noise seed (an integer)", min=0.0, max=4294967295.0),
        "adc_bits": Param(0.0, "1", "ADC resolution in bits (0: no quantisation)", min=0.0, max=24.0),
        "adc_ref": Param(5.0, "V", "ADC reference voltage", min=1e-3),
    }
    inputs = {"x": Port("mm", "tip position")}
    outputs = {"V": Port("V", "flex-sensor voltage V_sensor")}
    states = {"x_f": State(0.0, "mm", "tip position seen through the sensor lag")}

    def deriv(self, t, x, u, p):
        return {"x_f": (u.x - x.x_f) / p.tau}

    def output(self, t, x, u, p):
        v_nor = sp.tan(minimum(p.N2 * x.x_f / p.x_s, 1.5)) / p.N1
        v = p.V_min + (p.V_max - p.V_min) * v_nor + p.noise_std * gauss_noise(p.seed, sp.floor(t * p.noise_rate))
        lsb = p.adc_ref / 2**p.adc_bits
        return {"V": sp.Piecewise((v, p.adc_bits < 0.5), (lsb * sp.floor(v / lsb + sp.Rational(1, 2)), True))}


PWM_FULL_SCALE = 255       # the driver's largest PWM count: V = V_supply at 255


class PwmDriver(Block):
    """The SMA-2 voltage driver with saturation.

    mode 0: the input V_cmd is a voltage command, saturated to [0, V_max];
    mode 1: the input pwm is a PWM count, saturated to [0, 255]: V = V_supply pwm/255
    (the effective DC voltage of a filtered PWM stage: power V^2/R; READING.md 1.3).
    """

    params = {
        "mode": Param(0.0, "1", "0: voltage command, 1: PWM counts", min=0.0, max=1.0),
        "V_max": Param(6.0, "V", "largest voltage the driver delivers", min=0.0),
        "V_supply": Param(6.0, "V", "voltage at PWM 255", min=0.0),
    }
    inputs = {"V_cmd": Port("V", "SMA-2 voltage command (saturated to [0, V_max])", min=-100.0, max=100.0),
              "pwm": Port("1", "SMA-2 PWM count (saturated to [0, 255])", min=-1e4, max=1e4)}
    outputs = {"V": Port("V", "voltage across the SMA-2 wire")}

    def output(self, t, x, u, p):
        return {"V": sp.Piecewise((p.V_supply * clip(u.pwm, 0, PWM_FULL_SCALE) / PWM_FULL_SCALE, p.mode > 0.5),
                                  (clip(u.V_cmd, 0, p.V_max), True))}
