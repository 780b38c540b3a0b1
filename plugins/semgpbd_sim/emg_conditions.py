"""Real-world recording conditions of the simulated armband (issue 13), as ``emg/sim`` options.

Every condition is a group of options with physical units; each group can be set to one of
three severities (:data:`SEVERITIES`):

``none``
    the clean simulator as it was before these conditions existed (5 µV mains with small
    3rd/5th harmonics, 2 µV amplifier noise, 5 mV ADC range, nothing else). ``conditions =
    "none"`` is the one switch that turns every condition off.
``typical``
    a typical lab session (the default of ``emg/sim``): a freshly donned armband on a
    seated subject, a shielded cable, a short session.
``severe``
    a bad but possible session: loose electrodes and cable, the armband slipping, a fatigued
    subject, an unshielded room, a lossy radio link.

The figures behind each default are in ``docs/emg-simulation.md`` (with the literature).

Conditions (:data:`CONDITIONS`) and their options:

``motion``
    ``motion_uv_per_m_s2`` motion artefact per m/s² of forearm acceleration (µV per m/s²;
    driven by :meth:`SimEmgSource.set_artefact_drive`, e.g. the sim arm during
    hand-guiding), ``cable_uv`` peak of a cable-motion transient (µV), ``cable_events_per_min``
    their mean rate (1/min), ``motion_band_hz`` upper corner of the artefact band (Hz).
``baseline``
    ``dc_offset_uv`` spread (SD) of the per-electrode DC offsets (µV), ``wander_uv`` RMS of
    the baseline wander (µV), ``wander_hz`` its corner frequency (Hz).
``sweat``
    ``sweat_gain_pct`` EMG amplitude change per channel once the skin is moist (%, each channel
    ×0.5-1.5), ``sweat_tau_min`` its time constant (min).
``shift``
    ``shift_mm`` rotation of the armband around the forearm during the session, along the
    skin (mm, + towards the ulna), reached linearly over ``shift_time_min`` (min).
``fatigue``
    ``fatigue_mdf_pct_per_s`` median-frequency decline during a sustained maximal contraction
    (%/s of the fresh MDF), ``fatigue_rms_pct_per_s`` amplitude rise in the same contraction
    (%/s), ``fatigue_recovery_s`` recovery time constant at rest (s).
``motor_units``
    ``sparse_units_per_channel`` superficial low-threshold motor units right under each
    electrode (count; sparse, non-Gaussian firing at low force, content to ~400 Hz),
    ``cv_spread_m_s`` conduction velocity gain from the first- to the last-recruited units
    (m/s; MUAPs narrow with size, so the MDF rises with force), ``mu_amplitude_cv`` scatter
    of motor-unit amplitudes at one size (CV; a few big units make the amplitude heavy-tailed).
``crosstalk``
    ``crosstalk_depth_mm`` how much deeper the last-recruited units lie than the first (mm;
    deep sources spread wider, so crosstalk grows with the contraction level).
``mains``
    ``mains_uv`` mains residual amplitude (µV, per channel ×0.5-1.5; the frequency is
    ``emg.mains_hz``), ``mains_harmonics`` 3rd-harmonic amplitude relative to the fundamental
    (the 5th is half of it), ``noise_uv`` amplifier noise RMS (µV).
``clipping``
    ``full_scale_mv`` ADC / amplifier range (± mV; samples beyond it are clipped),
    ``adc_bits`` ADC resolution over that range (bits; 0 = no quantisation).
``dropouts``
    ``packet_loss_pct`` share of packets (reads) lost on the link (%), ``loss_burst_packets``
    mean length of a loss burst (packets). A lost packet is a sequence gap, as on real
    backends.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["SEVERITIES", "CONDITIONS", "CONDITION_OPTIONS", "OPTION_SPECS", "EmgConditions",
           "condition_options", "preset_options", "make_conditions"]

#: severity presets, from the clean simulator to a bad session
SEVERITIES: tuple[str, ...] = ("none", "typical", "severe")

#: option name -> (unit, lowest, highest, meaning)
OPTION_SPECS: dict[str, tuple[str, float, float, str]] = {
    "motion_uv_per_m_s2": ("uV/(m/s^2)", 0.0, 10000.0, "motion artefact per m/s^2 of forearm acceleration"),
    "cable_uv": ("uV", 0.0, 5000.0, "peak of a cable-motion transient"),
    "cable_events_per_min": ("1/min", 0.0, 600.0, "mean rate of cable-motion transients"),
    "motion_band_hz": ("Hz", 0.5, 50.0, "upper corner of the motion-artefact band"),
    "dc_offset_uv": ("uV", 0.0, 5000.0, "SD of the per-electrode DC offsets"),
    "wander_uv": ("uV", 0.0, 5000.0, "RMS of the baseline wander"),
    "wander_hz": ("Hz", 0.01, 5.0, "corner frequency of the baseline wander"),
    "sweat_gain_pct": ("%", 0.0, 200.0, "EMG amplitude change once the skin is moist"),
    "sweat_tau_min": ("min", 0.01, 600.0, "time constant of the electrode-skin impedance drift"),
    "shift_mm": ("mm", -50.0, 50.0, "armband rotation along the skin during the session (+ towards the ulna)"),
    "shift_time_min": ("min", 0.01, 600.0, "time over which the rotation accumulates (linearly)"),
    "fatigue_mdf_pct_per_s": ("%/s", 0.0, 10.0, "MDF decline during a sustained maximal contraction"),
    "fatigue_rms_pct_per_s": ("%/s", 0.0, 10.0, "EMG amplitude rise during a sustained maximal contraction"),
    "fatigue_recovery_s": ("s", 1.0, 3600.0, "recovery time constant of fatigue at rest"),
    "sparse_units_per_channel": ("count", 0.0, 8.0, "superficial low-threshold units under each electrode"),
    "cv_spread_m_s": ("m/s", 0.0, 3.0, "conduction-velocity gain from first- to last-recruited units"),
    "mu_amplitude_cv": ("ratio", 0.0, 3.0, "scatter (CV) of motor-unit amplitudes at one size"),
    "crosstalk_depth_mm": ("mm", 0.0, 10.0, "extra depth of the last-recruited units (crosstalk grows with level)"),
    "mains_uv": ("uV", 0.0, 1000.0, "mains residual amplitude (frequency: emg.mains_hz)"),
    "mains_harmonics": ("ratio", 0.0, 1.0, "3rd-harmonic amplitude / fundamental (5th: half of it)"),
    "noise_uv": ("uV", 0.0, 1000.0, "amplifier noise RMS"),
    "full_scale_mv": ("mV", 0.1, 100.0, "ADC / amplifier range (+-); beyond it samples clip"),
    "adc_bits": ("bits", 0.0, 24.0, "ADC resolution over the range (0 = none)"),
    "packet_loss_pct": ("%", 0.0, 50.0, "share of packets lost on the link"),
    "loss_burst_packets": ("packets", 1.0, 100.0, "mean length of a loss burst"),
}

#: condition -> its options
CONDITION_OPTIONS: dict[str, tuple[str, ...]] = {
    "motion": ("motion_uv_per_m_s2", "cable_uv", "cable_events_per_min", "motion_band_hz"),
    "baseline": ("dc_offset_uv", "wander_uv", "wander_hz"),
    "sweat": ("sweat_gain_pct", "sweat_tau_min"),
    "shift": ("shift_mm", "shift_time_min"),
    "fatigue": ("fatigue_mdf_pct_per_s", "fatigue_rms_pct_per_s", "fatigue_recovery_s"),
    "motor_units": ("sparse_units_per_channel", "cv_spread_m_s", "mu_amplitude_cv"),
    "crosstalk": ("crosstalk_depth_mm",),
    "mains": ("mains_uv", "mains_harmonics", "noise_uv"),
    "clipping": ("full_scale_mv", "adc_bits"),
    "dropouts": ("packet_loss_pct", "loss_burst_packets"),
}
#: condition names, in a stable order
CONDITIONS: tuple[str, ...] = tuple(CONDITION_OPTIONS)

# severity -> option values (the figures are explained in docs/emg-simulation.md)
_PRESETS: dict[str, dict[str, float]] = {
    "none": dict(
        motion_uv_per_m_s2=0.0, cable_uv=0.0, cable_events_per_min=0.0, motion_band_hz=10.0,
        dc_offset_uv=0.0, wander_uv=0.0, wander_hz=0.3,
        sweat_gain_pct=0.0, sweat_tau_min=10.0,
        shift_mm=0.0, shift_time_min=10.0,
        fatigue_mdf_pct_per_s=0.0, fatigue_rms_pct_per_s=0.0, fatigue_recovery_s=30.0,
        sparse_units_per_channel=0, cv_spread_m_s=0.0, mu_amplitude_cv=0.2,
        crosstalk_depth_mm=0.0,
        mains_uv=5.0, mains_harmonics=0.15, noise_uv=2.0,
        full_scale_mv=5.0, adc_bits=0,
        packet_loss_pct=0.0, loss_burst_packets=1.0,
    ),
    "typical": dict(
        motion_uv_per_m_s2=20.0, cable_uv=40.0, cable_events_per_min=4.0, motion_band_hz=10.0,
        dc_offset_uv=30.0, wander_uv=10.0, wander_hz=0.3,
        sweat_gain_pct=10.0, sweat_tau_min=10.0,
        shift_mm=2.0, shift_time_min=20.0,
        fatigue_mdf_pct_per_s=0.5, fatigue_rms_pct_per_s=0.5, fatigue_recovery_s=30.0,
        sparse_units_per_channel=3, cv_spread_m_s=1.5, mu_amplitude_cv=1.2,
        crosstalk_depth_mm=3.0,
        mains_uv=10.0, mains_harmonics=0.3, noise_uv=3.0,
        full_scale_mv=5.0, adc_bits=16,
        packet_loss_pct=0.2, loss_burst_packets=2.0,
    ),
    "severe": dict(
        motion_uv_per_m_s2=150.0, cable_uv=400.0, cable_events_per_min=20.0, motion_band_hz=15.0,
        dc_offset_uv=800.0, wander_uv=80.0, wander_hz=0.5,
        sweat_gain_pct=40.0, sweat_tau_min=3.0,
        shift_mm=10.0, shift_time_min=3.0,
        fatigue_mdf_pct_per_s=1.0, fatigue_rms_pct_per_s=1.0, fatigue_recovery_s=120.0,
        sparse_units_per_channel=6, cv_spread_m_s=2.5, mu_amplitude_cv=1.8,
        crosstalk_depth_mm=6.0,
        mains_uv=100.0, mains_harmonics=0.6, noise_uv=6.0,
        full_scale_mv=1.5, adc_bits=8,
        packet_loss_pct=3.0, loss_burst_packets=5.0,
    ),
}

_INT_OPTIONS = frozenset({"sparse_units_per_channel", "adc_bits"})


def _check_severity(severity: str) -> str:
    if severity not in SEVERITIES:
        raise ValueError(f"severity must be one of {', '.join(SEVERITIES)}, got {severity!r}")
    return severity


def _check_option(name: str, value: Any) -> float | int:
    if name not in OPTION_SPECS:
        raise ValueError(f"unknown emg/sim condition option {name!r}; valid: {', '.join(OPTION_SPECS)}")
    unit, lo, hi, _ = OPTION_SPECS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise ValueError(f"{name} must be a finite number in [{lo:g}, {hi:g}] {unit}, got {value!r}")
    if name in _INT_OPTIONS:
        if int(value) != value:
            raise ValueError(f"{name} must be an integer in [{lo:g}, {hi:g}] {unit}, got {value!r}")
        return int(value)
    return float(value)


@dataclass(frozen=True)
class EmgConditions:
    """The recording conditions of one simulated session (see the module docstring).

    Defaults are the ``typical`` preset. Build with :func:`make_conditions` (a preset plus
    overrides); every value is checked (finite, in its range) on construction.
    """

    motion_uv_per_m_s2: float = _PRESETS["typical"]["motion_uv_per_m_s2"]
    cable_uv: float = _PRESETS["typical"]["cable_uv"]
    cable_events_per_min: float = _PRESETS["typical"]["cable_events_per_min"]
    motion_band_hz: float = _PRESETS["typical"]["motion_band_hz"]
    dc_offset_uv: float = _PRESETS["typical"]["dc_offset_uv"]
    wander_uv: float = _PRESETS["typical"]["wander_uv"]
    wander_hz: float = _PRESETS["typical"]["wander_hz"]
    sweat_gain_pct: float = _PRESETS["typical"]["sweat_gain_pct"]
    sweat_tau_min: float = _PRESETS["typical"]["sweat_tau_min"]
    shift_mm: float = _PRESETS["typical"]["shift_mm"]
    shift_time_min: float = _PRESETS["typical"]["shift_time_min"]
    fatigue_mdf_pct_per_s: float = _PRESETS["typical"]["fatigue_mdf_pct_per_s"]
    fatigue_rms_pct_per_s: float = _PRESETS["typical"]["fatigue_rms_pct_per_s"]
    fatigue_recovery_s: float = _PRESETS["typical"]["fatigue_recovery_s"]
    sparse_units_per_channel: int = int(_PRESETS["typical"]["sparse_units_per_channel"])
    cv_spread_m_s: float = _PRESETS["typical"]["cv_spread_m_s"]
    mu_amplitude_cv: float = _PRESETS["typical"]["mu_amplitude_cv"]
    crosstalk_depth_mm: float = _PRESETS["typical"]["crosstalk_depth_mm"]
    mains_uv: float = _PRESETS["typical"]["mains_uv"]
    mains_harmonics: float = _PRESETS["typical"]["mains_harmonics"]
    noise_uv: float = _PRESETS["typical"]["noise_uv"]
    full_scale_mv: float = _PRESETS["typical"]["full_scale_mv"]
    adc_bits: int = int(_PRESETS["typical"]["adc_bits"])
    packet_loss_pct: float = _PRESETS["typical"]["packet_loss_pct"]
    loss_burst_packets: float = _PRESETS["typical"]["loss_burst_packets"]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_option(f.name, getattr(self, f.name)))

    def to_dict(self) -> dict[str, float | int]:
        """Every option by name."""
        return dataclasses.asdict(self)

    def replace(self, **options: Any) -> "EmgConditions":
        """A copy with ``options`` changed (checked)."""
        for k in options:
            if k not in OPTION_SPECS:
                raise ValueError(f"unknown emg/sim condition option {k!r}; valid: {', '.join(OPTION_SPECS)}")
        return dataclasses.replace(self, **options)

    def active(self) -> tuple[str, ...]:
        """The conditions that differ from the clean (``none``) simulator."""
        clean = _PRESETS["none"]
        return tuple(c for c, names in CONDITION_OPTIONS.items()
                     if any(getattr(self, n) != clean[n] for n in names))


def condition_options(condition: str, severity: str) -> dict[str, float | int]:
    """The options of one ``condition`` (one of :data:`CONDITIONS`) at ``severity``.

    ``SimEmgSource(conditions="none", **condition_options("motion", "severe"))`` is the clean
    armband with only severe motion artefacts.
    """
    if condition not in CONDITION_OPTIONS:
        raise ValueError(f"unknown condition {condition!r}; valid: {', '.join(CONDITIONS)}")
    preset = _PRESETS[_check_severity(severity)]
    return {n: preset[n] for n in CONDITION_OPTIONS[condition]}


def preset_options(severity: str) -> dict[str, float | int]:
    """Every option at ``severity`` (one of :data:`SEVERITIES`)."""
    return dict(_PRESETS[_check_severity(severity)])


def make_conditions(preset: str = "typical", **overrides: Any) -> EmgConditions:
    """The ``preset`` severity for every condition, with single options overridden."""
    opts = preset_options(preset)
    for k, v in overrides.items():
        if k not in OPTION_SPECS:
            raise ValueError(f"unknown emg/sim condition option {k!r}; valid: {', '.join(OPTION_SPECS)}")
        opts[k] = v
    return EmgConditions(**opts)
