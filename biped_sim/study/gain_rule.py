r"""
The paper's gain rule measured: tracking error against excitation frequency / f_n.

The paper picks the natural frequency f_n of the PD gains from the structure's stiffness and
keeps the excitation at most half of it "so that there is no resonance". Here every joint
tracks a sinusoid ``q_d = q_mid + A sin(2 pi f t)`` (q_mid the middle of its range, A small)
through the in-process closed loop (:func:`biped_sim.run_closed_loop`: MuJoCo plant,
computed-torque law, 1 kHz), for a sweep of f / f_n. After the start-up transient has died
out the error of each joint is fitted by ``c + a sin + b cos`` at the excitation frequency
over whole periods; the error gain is ``|a + j b| / A`` (a Bode magnitude of the error),
reported for the worst joint.

What to expect, and the check: with the controller's link masses scaled by s (M, h and G
all scale with the masses), ``M qdd + h + G = s (M v + h + G)``, so with e = q_d - q

    e'' + s K_v e' + s K_p e = (1 - s) q_d'' + (1 - s) M^-1 (h + G).

Linearised about q_mid (G = G_0 + K_g (q - q_mid), h second order in the amplitude) this is
the linear system of :func:`analytic_gains`: without gravity a second-order high-pass,
``|E / A| = |1 - s| w^2 / |s K_p - w^2 + j w s K_v|``, with its corner at sqrt(s) f_n; the
gravity stiffness adds a floor at low frequencies. A resonance (a peak above the
high-frequency level) needs zeta < 1/sqrt(2 s): the configured zeta = 1 has none. With the
exact model (s = 1) the continuous-time error has no source at all; what is measured is the
sampling's (the acceleration computed at t_k is held over the step).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from biped_control.config import BipedConfig

#: Excitation frequencies, as fractions of f_n.
RATIOS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0)
#: Amplitude of every joint's sinusoid [rad] (2 deg: inside every joint's range).
AMPLITUDE = math.radians(2.0)
#: Periods fitted after the transient.
PERIODS = 3
#: Time constants 1 / (zeta w_n) allowed for the start-up transient to decay.
SETTLE_TIME_CONSTANTS = 12.0
#: (name, controller link-mass scale s, damping ratio or None for the configured one).
CASES = (('exact model', 1.0, None), ('masses x0.8', 0.8, None),
         ('masses x1.2', 1.2, None), ('masses x0.8, underdamped', 0.8, 0.3))


@dataclass(frozen=True)
class SinePlan:
    """Every joint on ``centre + amplitude sin(2 pi f t)``: the closed loop's reference."""

    centre: np.ndarray      # (10,) rad
    amplitude: float        # rad
    frequency_hz: float

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the reference (q, qd, qdd) at times `t` [s], each t.shape + (10,)."""
        w = 2.0 * math.pi * self.frequency_hz
        phase = w * np.asarray(t, dtype=float)[..., None]
        ones = np.ones_like(self.centre)
        return (self.centre + self.amplitude * np.sin(phase) * ones,
                self.amplitude * w * np.cos(phase) * ones,
                -self.amplitude * w * w * np.sin(phase) * ones)


def analytic_gains(config: BipedConfig, ratios: Sequence[float], scale: float,
                   zeta: float) -> list[float]:
    """
    Worst joint's |E / A| of the error dynamics linearised about its rest point, per f / f_n.

    From the Pinocchio model (not the MuJoCo plant that is measured): the rest point
    q_0 = q_mid - e_0 with the static offset of a wrong model, M = M(q_0) and the gravity
    stiffness K_g = dG/dq at q_0 (central differences), with
    ``[(s K_p - w^2 + j w s K_v) I + (1 - s) M^-1 K_g] E = (1 - s) (M^-1 K_g - w^2 I) Q_d``
    and Q_d = A on every joint; h is second order in the small amplitude and left out.
    """
    from biped_control.robot import Robot

    robot = Robot(config.robot)
    q_mid = np.tile(0.5 * (config.robot.lower_limits + config.robot.upper_limits), 2)
    n = len(q_mid)
    w_n = 2.0 * math.pi * config.controller.natural_frequency_hz
    k_p, k_v = w_n ** 2, 2.0 * zeta * w_n
    # The static offset e_0 first: s K_p e_0 = (1 - s) M^-1 G at q_0 = q_mid - e_0 (a wrong
    # model holds the leg off its reference), then linearise about q_0.
    q_0 = q_mid.copy()
    for _ in range(20):
        e_0 = (1 - scale) * np.linalg.solve(robot.mass_matrix(q_0), robot.gravity(q_0)) \
            / (scale * k_p)
        q_0 = q_mid - e_0
    step = 1e-6                                   # rad
    k_g = np.column_stack([(robot.gravity(q_0 + step * e) - robot.gravity(q_0 - step * e))
                           / (2.0 * step) for e in np.eye(n)])
    m_inv_kg = np.linalg.solve(robot.mass_matrix(q_0), k_g)
    gains = []
    for ratio in ratios:
        w = ratio * w_n
        lhs = complex(scale * k_p - w * w, w * scale * k_v) * np.eye(n) + (1 - scale) * m_inv_kg
        rhs = (1 - scale) * (m_inv_kg - w * w * np.eye(n)) @ np.ones(n)
        gains.append(float(np.max(np.abs(np.linalg.solve(lhs, rhs)))))
    return gains


def error_gain(t: np.ndarray, error: np.ndarray, frequency_hz: float,
               amplitude: float) -> np.ndarray:
    """Per joint |a + j b| / amplitude of the fit c + a sin + b cos of `error` (N, n) at f."""
    phase = 2.0 * math.pi * frequency_hz * t
    basis = np.column_stack([np.ones_like(t), np.sin(phase), np.cos(phase)])
    coefficients = np.linalg.lstsq(basis, error, rcond=None)[0]
    return np.hypot(coefficients[1], coefficients[2]) / amplitude


def measure(config: BipedConfig, ratio: float, scale: float, zeta: float) -> float:
    """Worst joint's error gain at f = ratio f_n with model mass `scale` and damping `zeta`."""
    from biped_sim.closed_loop import run_closed_loop

    f_n = config.controller.natural_frequency_hz
    frequency = ratio * f_n
    robot = config.robot
    centre = np.tile(0.5 * (robot.lower_limits + robot.upper_limits), 2)
    settle = SETTLE_TIME_CONSTANTS / (zeta * 2.0 * math.pi * f_n)
    window = PERIODS / frequency
    controller = dataclasses.replace(config.controller, model_mass_scale=scale,
                                     damping_ratio=zeta, integral_gain=0.0)
    plant = dataclasses.replace(config.plant, disturbance_amplitude=(0.0,) * len(centre))
    result = run_closed_loop(SinePlan(centre, AMPLITUDE, frequency), settle + window,
                             config=config, controller=controller, plant=plant, terms=False)
    keep = result.t >= result.t[-1] - window
    return float(np.max(error_gain(result.t[keep], result.error[keep], frequency, AMPLITUDE)))


def run_gain_rule(config: BipedConfig, ratios: Sequence[float] = RATIOS) -> dict[str, Any]:
    """
    Return the report's gain-rule section: measured and analytic error gains per case.

    Each case of CASES is run at every ratio of `ratios`; the section also says what the
    paper's rule (f <= 0.5 f_n) means here: the gains at 0.5 and 1.0 and whether any
    case's measured curve has a resonance peak (a gain above its value at the top ratio).
    """
    zeta_configured = config.controller.damping_ratio
    cases = []
    for name, scale, zeta in CASES:
        zeta = zeta_configured if zeta is None else zeta
        measured = [measure(config, r, scale, zeta) for r in ratios]
        analytic = analytic_gains(config, ratios, scale, zeta)
        peak = int(np.argmax(measured))
        cases.append({'name': name, 'model_mass_scale': scale, 'damping_ratio': zeta,
                      'measured_gain': measured, 'analytic_gain': analytic,
                      'peak_ratio': float(ratios[peak]),
                      'resonance': bool(measured[peak] > 1.05 * measured[-1])})
    return {
        'natural_frequency_hz': config.controller.natural_frequency_hz,
        'damping_ratio': zeta_configured, 'timestep_s': config.plant.timestep,
        'amplitude_rad': AMPLITUDE, 'ratios': list(ratios), 'cases': cases,
        'method': f'every joint on q_mid + {math.degrees(AMPLITUDE):g}° sin(2π f t) in the '
                  'in-process closed loop; after the transient, the error fitted by '
                  f'c + a sin + b cos over {PERIODS} periods; gain |a + jb| / A of the worst '
                  'joint; analytic: the error dynamics linearised about q_mid with M and '
                  'dG/dq from the Pinocchio model',
    }
